// Keeps the daemon library non-empty until its first sources land.
namespace metabench::daemon {}
