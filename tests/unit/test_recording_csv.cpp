// Recordings from other instruments: separators, encodings and line ends, preambles, decimal commas,
// quoting, unit conversions, recognised and mapped columns, time from a rate, and every refused file with the
// line and column it names.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "analysis/recording/recording_csv.h"

using namespace metabench::analysis;

namespace {

// The message of the RecordingError that parsing throws ("" when it throws none).
std::string errorOf(const std::string& text, const RecordingOptions& options = {}) {
  try {
    parseRecordingCsv(text, "rec.csv", options);
  } catch (const RecordingError& e) {
    return e.what();
  }
  return "";
}

RecordingOptions mapping(std::string force, std::string position, std::string time = "") {
  RecordingOptions o;
  o.map.force_n = std::move(force);
  o.map.position_mm = std::move(position);
  o.map.t_s = std::move(time);
  return o;
}

TEST(RecordingCsv, EachSeparatorIsDetectedFromTheHeader) {
  struct Case {
    const char* text;
    char separator;
  };
  for (const Case& c : {Case{"t_s,force_n,position_mm\n0,1.5,0.25\n0.1,2.5,0.5\n", ','},
                        Case{"t_s;force_n;position_mm\n0;1.5;0.25\n0.1;2.5;0.5\n", ';'},
                        Case{"t_s\tforce_n\tposition_mm\n0\t1.5\t0.25\n0.1\t2.5\t0.5\n", '\t'}}) {
    SCOPED_TRACE(c.text);
    Recording r = parseRecordingCsv(c.text, "rec.csv");
    EXPECT_EQ(r.separator, c.separator);
    ASSERT_EQ(r.rows, 2u);
    EXPECT_EQ(r.t_s, (std::vector<double>{0, 0.1}));
    EXPECT_EQ(r.force_n, (std::vector<double>{1.5, 2.5}));
    EXPECT_EQ(r.position_mm, (std::vector<double>{0.25, 0.5}));
    EXPECT_EQ(r.header_line, 1);
    EXPECT_EQ(r.first_data_line, 2);
    EXPECT_FALSE(r.decimal_comma);
  }
}

TEST(RecordingCsv, ByteOrderMarkAndCrlfAreAccepted) {
  Recording r =
      parseRecordingCsv("\xEF\xBB\xBFTime (s),Load (N),Travel (mm)\r\n0,1,2\r\n1,3,4\r\n", "rec.csv");
  EXPECT_EQ(r.time_column, "Time (s)");  // not "\xEF\xBB\xBFTime (s)"
  EXPECT_EQ(r.force_n, (std::vector<double>{1, 3}));
  EXPECT_EQ(r.position_mm, (std::vector<double>{2, 4}));  // no '\r' left on the last cell
}

TEST(RecordingCsv, CommentsMetadataAndBlankLinesBeforeTheHeader) {
  std::string text =
      "# exported by a gauge\n"
      "Operator: X\n"
      "\n"
      "Date,2026-12-01\n"
      "# the table\n"
      "Time (s);Force [N];Position [mm]\n"
      "\n"
      "0;1;2\n"
      "# a note between rows\n"
      "1;3;4\n"
      ";;\n";
  Recording r = parseRecordingCsv(text, "rec.csv");
  EXPECT_EQ(r.header_line, 6);
  EXPECT_EQ(r.first_data_line, 8);
  EXPECT_EQ(r.comment_lines, 3);
  EXPECT_EQ(r.metadata, (std::vector<std::string>{"Operator: X", "Date,2026-12-01"}));
  EXPECT_EQ(r.separator, ';');
  EXPECT_EQ(r.rows, 2u);
  EXPECT_EQ(r.force_n, (std::vector<double>{1, 3}));
}

TEST(RecordingCsv, DecimalCommaWithSemicolonOrTab) {
  for (const char* text : {"Time (s);Load (N);Travel (mm)\n0,5;3,65;-1,25\n1;4;2\n",
                           "Time (s)\tLoad (N)\tTravel (mm)\n0,5\t3,65\t-1,25\n1\t4\t2\n"}) {
    SCOPED_TRACE(text);
    Recording r = parseRecordingCsv(text, "rec.csv");
    EXPECT_TRUE(r.decimal_comma);
    EXPECT_EQ(r.t_s, (std::vector<double>{0.5, 1}));
    EXPECT_EQ(r.force_n, (std::vector<double>{3.65, 4}));
    EXPECT_EQ(r.position_mm, (std::vector<double>{-1.25, 2}));
  }
}

TEST(RecordingCsv, DecimalCommaWithCommaSeparatorIsRefusedWithAHint) {
  std::string e = errorOf("Time (s),Load (N),Travel (mm)\n0,3,65,1\n");
  EXPECT_NE(e.find("rec.csv:2: 4 cells, the header (line 1) has 3 columns"), std::string::npos) << e;
  EXPECT_NE(e.find("decimal commas need ';' or tab"), std::string::npos) << e;
  e = errorOf("Time (s),Load (N),Travel (mm)\n0,\"3,65\",1\n");
  EXPECT_NE(e.find("rec.csv:2: column 'Load (N)': '3,65' is not a number"), std::string::npos) << e;
}

TEST(RecordingCsv, QuotedCellsFollowRfc4180) {
  std::string text =
      "Note,\"two\nlines\"\n"  // a metadata line whose quoted cell spans lines 1-2
      "\"Time (s)\",\"Gauge 1, load (N)\",\"Travel \"\"x\"\" (mm)\",Comment\n"
      "\"0\",\"1.5\",2,\"a, b\"\n"
      "1,2,3,\"say \"\"hi\"\"\"\n";
  Recording r = parseRecordingCsv(text, "rec.csv", mapping("", "Travel \"x\" (mm)"));
  EXPECT_EQ(r.header_line, 3);
  EXPECT_EQ(r.first_data_line, 4);
  EXPECT_EQ(r.force_column, "Gauge 1, load (N)");
  EXPECT_EQ(r.position_column, "Travel \"x\" (mm)");
  EXPECT_EQ(r.force_n, (std::vector<double>{1.5, 2}));
  EXPECT_EQ(r.position_mm, (std::vector<double>{2, 3}));
  // A quote inside an unquoted cell is an ordinary character.
  Recording q = parseRecordingCsv("Specimen: 5\" rod\nTime (s),Load (N),Travel (mm)\n0,1,2\n", "rec.csv");
  EXPECT_EQ(q.metadata, (std::vector<std::string>{"Specimen: 5\" rod"}));
}

TEST(RecordingCsv, TrailingEmptyColumnsAreIgnored) {
  Recording r = parseRecordingCsv("Time (s),Load (N),Travel (mm),,\n0,1,2,,\n1,3,4\n2,5,6,\n", "rec.csv");
  EXPECT_EQ(r.rows, 3u);
  EXPECT_EQ(r.force_n, (std::vector<double>{1, 3, 5}));
}

// Each unit: the value in the file times its definition.
TEST(RecordingCsv, EachUnitIsConvertedToNewtonMillimetreSecond) {
  struct Case {
    const char* header;  // the column's name
    int quantity;        // 0 force, 1 position, 2 time
    double factor;
  };
  const Case cases[] = {
      {"Load (N)", 0, 1},
      {"Force [kN]", 0, 1000},
      {"Force (mN)", 0, 0.001},
      {"Load (lbf)", 0, 4.4482216152605},
      {"Force (gf)", 0, 0.00980665},
      {"Force (kgf)", 0, 9.80665},
      {"force_lbf", 0, 4.4482216152605},
      {"Travel (mm)", 1, 1},
      {"Position [in]", 1, 25.4},
      {"Displacement (cm)", 1, 10},
      {"Extension (m)", 1, 1000},
      {"position_in", 1, 25.4},
      {"Time (s)", 2, 1},
      {"Time (ms)", 2, 0.001},
      {"Time [min]", 2, 60},
      {"time_ms", 2, 0.001},
  };
  const char* names[] = {"Load (N)", "Travel (mm)", "Time (s)"};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.header);
    std::string header, row1, row2;
    for (int q = 0; q < 3; ++q) {
      header += std::string(q ? "," : "") + (q == c.quantity ? c.header : names[q]);
    }
    Recording r = parseRecordingCsv(header + "\n2,3,4\n5,6,7\n", "rec.csv");
    const std::vector<double>& got = c.quantity == 0 ? r.force_n : c.quantity == 1 ? r.position_mm : r.t_s;
    const double written[2][3] = {{2, 3, 4}, {5, 6, 7}};
    for (int i = 0; i < 2; ++i) EXPECT_DOUBLE_EQ(got[i], written[i][c.quantity] * c.factor);
    const std::string& column = c.quantity == 0   ? r.force_column
                                : c.quantity == 1 ? r.position_column
                                                  : r.time_column;
    EXPECT_EQ(column, c.header);
  }
}

TEST(RecordingCsv, UnitsAreReportedAsWritten) {
  Recording r = parseRecordingCsv("Time (ms),Force [kN],Position [in]\n0,1,2\n", "rec.csv");
  EXPECT_EQ(r.force_unit, "kN");
  EXPECT_EQ(r.position_unit, "in");
  EXPECT_EQ(r.time_unit, "ms");
}

TEST(RecordingCsv, StandardAndCommonNamesAreRecognisedCaseInsensitively) {
  struct Case {
    const char* header;
    const char *force, *position, *time;
  };
  for (const Case& c : {
           Case{"t_s,force_n,position_mm", "force_n", "position_mm", "t_s"},
           Case{"T_S,FORCE_N,DEFLECTION_MM", "FORCE_N", "DEFLECTION_MM", "T_S"},
           Case{"TIME (S),LOAD [KN],TRAVEL (MM)", "LOAD [KN]", "TRAVEL (MM)", "TIME (S)"},
           Case{"Test time (s),Standard force (N),Crosshead extension (mm)", "Standard force (N)",
                "Crosshead extension (mm)", "Test time (s)"},
           Case{"Displacement (mm),Load (N),Time (s)", "Load (N)", "Displacement (mm)", "Time (s)"},
           // metabench's own export: the stage position is the position, not the deflection.
           Case{"seq,t_s,position_mm,force_n,deflection_mm", "force_n", "position_mm", "t_s"},
           // The bare word wins over a longer name.
           Case{"Cycle time (s),Time (s),Load (N),Travel (mm)", "Load (N)", "Travel (mm)", "Time (s)"},
       }) {
    SCOPED_TRACE(c.header);
    std::string text = std::string(c.header) + "\n";
    std::size_t columns = std::count(text.begin(), text.end(), ',') + 1;
    for (int row = 1; row <= 2; ++row) {
      for (std::size_t i = 0; i < columns; ++i) text += (i ? "," : "") + std::to_string(row);
      text += "\n";
    }
    Recording r = parseRecordingCsv(text, "rec.csv");
    EXPECT_EQ(r.force_column, c.force);
    EXPECT_EQ(r.position_column, c.position);
    EXPECT_EQ(r.time_column, c.time);
  }
}

TEST(RecordingCsv, KilonewtonHeaderInLowerCaseSnakeForm) {
  Recording r = parseRecordingCsv("t_s,force_kn,position_mm\n0,0.5,1\n", "rec.csv");
  EXPECT_DOUBLE_EQ(r.force_n[0], 500);
  EXPECT_EQ(r.force_unit, "kn");
}

TEST(RecordingCsv, MappingByHeaderText) {
  std::string text = "Kraft (kN);Weg [in];Zeit (ms);Load (N)\n1;2;3;9\n4;5;6;9\n";
  Recording r = parseRecordingCsv(text, "rec.csv", mapping("Kraft (kN)", "Weg [in]", "Zeit (ms)"));
  EXPECT_EQ(r.force_column, "Kraft (kN)");
  EXPECT_EQ(r.force_n, (std::vector<double>{1000, 4000}));  // not the recognised "Load (N)"
  EXPECT_DOUBLE_EQ(r.position_mm[1], 5 * 25.4);
  EXPECT_DOUBLE_EQ(r.t_s[0], 0.003);
  EXPECT_EQ(r.time_unit, "ms");
}

TEST(RecordingCsv, MappedColumnWithoutUnitIsReadInTheTargetUnit) {
  Recording r = parseRecordingCsv("Kraft,Weg,Zeit\n1,2,3\n", "rec.csv", mapping("Kraft", "Weg", "Zeit"));
  EXPECT_EQ(r.force_n, (std::vector<double>{1}));
  EXPECT_EQ(r.position_mm, (std::vector<double>{2}));
  EXPECT_EQ(r.t_s, (std::vector<double>{3}));
  EXPECT_EQ(r.force_unit, "");
}

TEST(RecordingCsv, MappingOneColumnRecognisesTheOthers) {
  Recording r =
      parseRecordingCsv("Time (s),Kraft (lbf),Travel (mm)\n0,1,2\n", "rec.csv", mapping("Kraft (lbf)", ""));
  EXPECT_DOUBLE_EQ(r.force_n[0], 4.4482216152605);
  EXPECT_EQ(r.position_column, "Travel (mm)");
}

TEST(RecordingCsv, UnitsRowBelowTheNames) {
  std::string text =
      "\"Time\",\"Extension\",\"Load\"\n"
      "\"(s)\",\"(in)\",\"(kN)\"\n"
      "\"0.5\",\"1\",\"2\"\n";
  Recording r = parseRecordingCsv(text, "rec.csv");
  EXPECT_TRUE(r.units_row);
  EXPECT_EQ(r.first_data_line, 3);
  EXPECT_EQ(r.force_column, "Load");
  EXPECT_EQ(r.force_unit, "kN");
  EXPECT_DOUBLE_EQ(r.force_n[0], 2000);
  EXPECT_DOUBLE_EQ(r.position_mm[0], 25.4);
  EXPECT_DOUBLE_EQ(r.t_s[0], 0.5);
  // A mapped column takes its unit from the units row as well.
  Recording m =
      parseRecordingCsv("Kraft;Weg;Zeit\nkN;mm;s\n1;2;3\n", "rec.csv", mapping("Kraft", "Weg", "Zeit"));
  EXPECT_TRUE(m.units_row);
  EXPECT_DOUBLE_EQ(m.force_n[0], 1000);
}

TEST(RecordingCsv, InvertForce) {
  RecordingOptions o;
  o.invert_force = true;
  Recording r = parseRecordingCsv("t_s,force_n,position_mm\n0,-1.5,0\n1,2,1\n", "rec.csv", o);
  EXPECT_EQ(r.force_n, (std::vector<double>{1.5, -2}));
}

TEST(RecordingCsv, TimeFromASampleRateWhenThereIsNoTimeColumn) {
  RecordingOptions o;
  o.rate_hz = 50;
  Recording r = parseRecordingCsv("Load (N),Travel (mm)\n1,2\n3,4\n5,6\n", "rec.csv", o);
  ASSERT_EQ(r.t_s.size(), 3u);
  EXPECT_DOUBLE_EQ(r.t_s[0], 0);
  EXPECT_DOUBLE_EQ(r.t_s[2], 2.0 / 50);
  EXPECT_EQ(r.time_column, "");
}

TEST(RecordingCsv, ManyRowsParse) {
  std::string text = "Time (s);Load (N);Travel (mm)\n";
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    text += std::to_string(i) + ",5;" + std::to_string(i % 100) + ",25;" + std::to_string(i) + "\n";
  }
  Recording r = parseRecordingCsv(text, "big.csv");
  ASSERT_EQ(r.rows, static_cast<std::size_t>(n));
  EXPECT_DOUBLE_EQ(r.t_s[n - 1], n - 1 + 0.5);
  EXPECT_DOUBLE_EQ(r.force_n[123], 23.25);
}

// ---- refused files: each message names the file, the line and the column ----

struct Refused {
  const char* name;
  std::string text;
  std::vector<std::string> expected;  // each must appear in the message
  RecordingOptions options = {};
};

// gtest prints a case by its name, not its bytes.
void PrintTo(const Refused& c, std::ostream* os) {
  *os << c.name;
}

class RecordingCsvRefuses : public ::testing::TestWithParam<Refused> {};

TEST_P(RecordingCsvRefuses, WithAMessageNamingLineAndColumn) {
  const Refused& c = GetParam();
  std::string e = errorOf(c.text, c.options);
  ASSERT_FALSE(e.empty()) << "accepted";
  for (const auto& part : c.expected)
    EXPECT_NE(e.find(part), std::string::npos) << "'" << part << "' in:\n" << e;
}

RecordingOptions withRate(double rate_hz) {
  RecordingOptions o;
  o.rate_hz = rate_hz;
  return o;
}

INSTANTIATE_TEST_SUITE_P(
    Cases, RecordingCsvRefuses,
    ::testing::Values(
        Refused{"NotANumber",
                "# c\nTime (s),Load (N),Travel (mm)\n0,1,2\n1,abc,3\n",
                {"rec.csv:4: column 'Load (N)': 'abc' is not a number"}},
        Refused{"EmptyCell",
                "Time (s),Load (N),Travel (mm)\n0,1,2\n1,2,\n",
                {"rec.csv:3: column 'Travel (mm)': empty cell"}},
        Refused{"NoForceColumn",
                "Operator: X\nTime (s),Kraft,Travel (mm)\n0,1,2\n",
                {"rec.csv:2: no force column: found columns 'Time (s)', 'Kraft', 'Travel (mm)'",
                 "map one with --map force_n=\"...\""}},
        Refused{"NoPositionColumn",
                "Time (s),Load (N)\n0,1\n",
                {"rec.csv:1: no position column", "'Time (s)', 'Load (N)'", "--map position_mm="}},
        Refused{"NoTimeColumnWithoutRate",
                "Load (N),Travel (mm)\n1,2\n",
                {"rec.csv:1: no time column", "--map t_s=", "sample rate"}},
        Refused{"TimeColumnAndRate",
                "Time (s),Load (N),Travel (mm)\n0,1,2\n",
                {"rec.csv:1: the file has a time column 'Time (s)' and a sample rate"},
                withRate(100)},
        Refused{"NegativeRate", "Load (N),Travel (mm)\n1,2\n", {"sample rate -5 Hz"}, withRate(-5)},
        Refused{"BareNamesHaveNoUnit",
                "Force,Position,Time\n1,2,3\n",
                {"rec.csv:1: no force column", "'Force', 'Position', 'Time'", "read in N",
                 "rec.csv:1: no position column"}},
        Refused{"MappedColumnMissing",
                "Time (s),Load (N),Travel (mm)\n0,1,2\n",
                {"no column 'Kraft (N)' (mapped to force_n): found columns 'Time (s)', 'Load (N)'"},
                mapping("Kraft (N)", "")},
        Refused{"MappedTimeMissing",
                "Time (s),Load (N),Travel (mm)\n0,1,2\n",
                {"rec.csv:1: no column 'Zeit' (mapped to t_s)"},
                mapping("", "", "Zeit")},
        Refused{
            "UnknownForceUnit",
            "Time (s),Load (daN),Travel (mm)\n0,1,2\n",
            {"rec.csv:1: column 'Load (daN)': unknown force unit 'daN' (known: N, kN, mN, lbf, gf, kgf)"}},
        Refused{"UnknownPositionUnit",
                "Time (s),Load (N),Travel (ft)\n0,1,2\n",
                {"rec.csv:1: column 'Travel (ft)': unknown position unit 'ft' (known: mm, in, cm, m)"}},
        Refused{"UnknownTimeUnit",
                "Time (h),Load (N),Travel (mm)\n0,1,2\n",
                {"column 'Time (h)': unknown time unit 'h' (known: s, ms, min)"}},
        Refused{"UnknownUnitOfAMappedColumn",
                "T,Kraft (daN),Travel (mm)\n0,1,2\n",
                {"column 'Kraft (daN)': unknown force unit 'daN'"},
                mapping("Kraft (daN)", "", "T")},
        Refused{"TwoForceColumns",
                "Time (s),Load (N),Force (kN),Travel (mm)\n0,1,2,3\n",
                {"rec.csv:1: several force columns: 'Load (N)', 'Force (kN)'", "--map force_n="}},
        Refused{"MappedTextTwice",
                "Time (s),Load (N),Load (N),Travel (mm)\n0,1,2,3\n",
                {"column 'Load (N)' (mapped to force_n) appears twice"},
                mapping("Load (N)", "")},
        Refused{"TooFewCells",
                "Time (s),Load (N),Travel (mm)\n0,1,2\n1,2\n",
                {"rec.csv:3: 2 cells, the header (line 1) has 3 columns"}},
        Refused{"TooManyCells",
                "Time (s);Load (N);Travel (mm)\n0;1;2;7\n",
                {"rec.csv:2: 4 cells, the header (line 1) has 3 columns"}},
        Refused{"EmptyFile", "", {"rec.csv: empty file"}},
        Refused{"OnlyBlankLines", "\xEF\xBB\xBF\r\n  \n", {"rec.csv: empty file"}},
        Refused{"OnlyComments", "# a\n# b\n", {"rec.csv: no header line"}},
        Refused{"NoDataRows",
                "# c\nTime (s),Load (N),Travel (mm)\n\n,,\n",
                {"rec.csv:2: no data rows below the header"}},
        Refused{"NotUtf8",
                "Time (s),Load (N),Travel (mm)\n0,1,2\n1,\xE9,3\n",
                {"rec.csv:3: not UTF-8 (byte 0xE9 at character 3)"}},
        Refused{"Utf16", std::string("\xFF\xFET\0i\0", 6), {"rec.csv: the text is UTF-16"}},
        Refused{
            "TimeNotIncreasing",
            "Time (s),Load (N),Travel (mm)\n0,1,2\n0.5,1,2\n0.5,1,2\n0.2,1,2\n",
            {"rec.csv:4: column 'Time (s)': time 0.5 is not after 0.5 (line 3)",
             "rec.csv:5: column 'Time (s)': time 0.2 is not after 0.5 (line 4)", "2 problems in rec.csv"}},
        Refused{"NanIsNotANumber",
                "Time (s),Load (N),Travel (mm)\n0,nan,2\n",
                {"rec.csv:2: column 'Load (N)': 'nan' is not a number"}},
        Refused{"UnclosedQuote",
                "Time (s),Load (N),Travel (mm)\n0,\"1,2\n",
                {"rec.csv:2: a quoted cell is not closed"}}),
    [](const ::testing::TestParamInfo<Refused>& info) { return std::string(info.param.name); });

TEST(RecordingCsv, AllRowsAreCheckedAndAtMostTwentyProblemsListed) {
  std::string text = "Time (s),Load (N),Travel (mm)\n";
  for (int i = 0; i < 30; ++i) text += std::to_string(i) + ",x,1\n";
  try {
    parseRecordingCsv(text, "rec.csv");
    FAIL() << "accepted";
  } catch (const RecordingError& e) {
    EXPECT_EQ(e.count(), 30u);
    ASSERT_EQ(e.problems().size(), kMaxRecordingProblems);
    EXPECT_EQ(e.problems().front(), "rec.csv:2: column 'Load (N)': 'x' is not a number");
    EXPECT_EQ(e.problems().back(), "rec.csv:21: column 'Load (N)': 'x' is not a number");
    std::string what = e.what();
    EXPECT_EQ(what.rfind("30 problems in rec.csv:", 0), 0u) << what;
    EXPECT_NE(what.find("... and 10 more"), std::string::npos) << what;
  }
}

TEST(RecordingCsv, OneProblemIsTheWholeMessage) {
  EXPECT_EQ(errorOf("Time (s),Load (N),Travel (mm)\n0,1,abc\n"),
            "rec.csv:2: column 'Travel (mm)': 'abc' is not a number");
}

}  // namespace
