// Keeps the analysis library non-empty until its first sources land.
namespace metabench::analysis {}
