// `metabench calibration list` as text: every line within 100 columns, each column's cells aligned under its
// header (left edges for text, right edges for numbers) for calibrations of every model, the long values
// shortened; and the table helper's cutting and widths.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/cli/calibration_list.h"
#include "daemon/cli/text_table.h"

namespace metabench::cli {
namespace {

using json = nlohmann::json;

// A line as its characters (UTF-8 code points), so that columns are counted as a terminal shows them.
std::vector<std::string> chars(const std::string& line) {
  std::vector<std::string> out;
  for (unsigned char c : line) {
    if ((c & 0xC0) == 0x80 && !out.empty())
      out.back() += static_cast<char>(c);
    else
      out.emplace_back(1, static_cast<char>(c));
  }
  return out;
}

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::size_t from = 0;
  for (std::size_t at; (at = text.find('\n', from)) != std::string::npos; from = at + 1)
    out.push_back(text.substr(from, at - from));
  EXPECT_EQ(from, text.size()) << "the last line does not end in a newline";
  return out;
}

// Where each header starts and ends (in characters) on the header line.
struct Span {
  std::size_t from, to;  // [from, to)
};
Span span(const std::string& header_line, const std::string& header) {
  const auto c = chars(header_line);
  const auto h = chars(header);
  for (std::size_t i = 0; i + h.size() <= c.size(); ++i) {
    bool same = true;
    for (std::size_t k = 0; k < h.size() && same; ++k) same = c[i + k] == h[k];
    if (same && (i == 0 || c[i - 1] == " ")) return {i, i + h.size()};
  }
  ADD_FAILURE() << "no header '" << header << "' in: " << header_line;
  return {0, 0};
}

json calibration(int id, const std::string& model, json scope, const std::string& state, json before,
                 json after, const std::string& unit, json supersedes) {
  return {{"id", id},
          {"model", model},
          {"scope", scope},
          {"state", state},
          {"residual", {{"before", before}, {"after", after}, {"unit", unit}}},
          {"supersedes", supersedes},
          {"created_at", "2026-12-20T08:09:25.975Z"}};
}

TEST(CalibrationList, EveryModelsRowsFitIn100ColumnsAlignedUnderTheirHeaders) {
  json all = json::array();
  all.push_back(
      calibration(1, "load-frame", json::object(), "inactive", 0.0141234, 3.0712e-05, "mm", nullptr));
  all.push_back(calibration(2, "load-frame", json::object(), "active", 0.0141, 3.05e-05, "mm", 1));
  all.push_back(calibration(3, "bit-cell", {{"material", "PLA"}, {"batch", "demo-cal"}}, "active", 1.76,
                            0.16412, "N", nullptr));
  all.push_back(calibration(
      4, "bit-cell",
      {{"material", "PLA"}, {"printer", "prusa-mk4-with-a-long-name"}, {"batch", "demo-cal-2026-12-batch-A"}},
      "inactive", 155432.1, 1.07, "N", nullptr));
  all.push_back(calibration(5, "fold-row", {{"material", "ninjaflex"}}, "retired", 7.73, 7.52, "%", nullptr));
  all.push_back(calibration(1234, "slot-drive", {{"material", "PLA"}, {"batch", "M1"}}, "active", 2.98, 0.916,
                            "scatter", 7));
  all[5]["lab_state"] = "active";
  all[5]["origin"] = {{"bench", "bench-b"}, {"local_id", 3}, {"global_id", 12}};
  all.push_back({{"id", 1235}, {"model", "slot-drive"}, {"state", "active"}});  // fields missing

  const auto text = calibrationListText(all);
  const auto out = lines(text);
  ASSERT_EQ(out.size(), 1 + all.size() + 1) << text;  // the header, the rows, one note
  for (const auto& l : out) EXPECT_LE(chars(l).size(), 100u) << l;

  const std::string& head = out[0];
  const std::vector<std::string> left = {"model", "scope", "state", "unit", "created (UTC)"};
  const std::vector<std::string> right = {"id", "RMS before", "after", "replaces"};
  // The row lines, without the note (indented under the model).
  std::vector<std::string> rows;
  for (std::size_t i = 1; i < out.size(); ++i)
    if (out[i].rfind("     ", 0) != 0) rows.push_back(out[i]);
  ASSERT_EQ(rows.size(), all.size()) << text;
  for (const auto& r : rows) {
    const auto c = chars(r);
    for (const auto& h : left) {
      const Span s = span(head, h);
      ASSERT_LT(s.from, c.size()) << h << ": " << r;
      EXPECT_NE(c[s.from], " ") << "'" << h << "' cell does not start under its header: " << r;
      EXPECT_EQ(c[s.from - 1], " ") << "'" << h << "' cell does not start under its header: " << r;
    }
    for (const auto& h : right) {
      const Span s = span(head, h);
      ASSERT_LE(s.to, c.size()) << h << ": " << r;
      EXPECT_NE(c[s.to - 1], " ") << "'" << h << "' cell does not end under its header: " << r;
      EXPECT_TRUE(s.to == c.size() || c[s.to] == " ") << "'" << h << "' cell runs past its header: " << r;
    }
  }
  // The values as given, to three digits; the time to the minute; the long scope short, then cut.
  EXPECT_NE(rows[0].find("3.07e-05 mm"), std::string::npos) << rows[0];
  EXPECT_NE(rows[0].find("2026-12-20 08:09"), std::string::npos) << rows[0];
  EXPECT_NE(rows[3].find("1.55e+05"), std::string::npos) << rows[3];
  EXPECT_NE(rows[2].find("m=PLA,b=demo-cal "), std::string::npos) << rows[2];
  EXPECT_NE(rows[3].find("m=PLA,p=prusa-mk4"), std::string::npos) << rows[3];
  EXPECT_NE(rows[3].find("…"), std::string::npos) << rows[3];
  EXPECT_NE(rows[5].find("scatter"), std::string::npos) << rows[5];
  // The lab-wide state and the pulled copy's origin under its row.
  EXPECT_NE(out[7].find("lab-wide active; pulled from bench 'bench-b', its calibration 3 (lab id 12)"),
            std::string::npos)
      << out[7];
  EXPECT_EQ(chars(rows[6]).back(), "-") << "missing fields print as '-': " << rows[6];

  // Short scopes that fit are printed in full.
  json few = json::array({all[0], all[4]});
  EXPECT_NE(calibrationListText(few).find("material=ninjaflex"), std::string::npos)
      << calibrationListText(few);
}

TEST(CalibrationList, TheLabListFitsToo) {
  json all = json::array();
  for (int i = 0; i < 3; ++i)
    all.push_back(
        {{"global_id", 100 + i},
         {"bench", i == 2 ? "bench-in-the-far-corner-of-the-lab" : "bench-a"},
         {"local_id", i + 1},
         {"model", "bit-cell"},
         {"scope", {{"material", "PLA"}, {"printer", "prusa-mk4"}, {"batch", "batch-2026-12-20-a"}}},
         {"state", "active"},
         {"lab_state", i == 0 ? json("active") : json(nullptr)},
         {"created_at", "2026-12-20T08:09:25.975Z"}});
  const auto out = lines(labCalibrationListText(all));
  ASSERT_EQ(out.size(), 4u);
  for (const auto& l : out) EXPECT_LE(chars(l).size(), 100u) << l;
  const Span lab = span(out[0], "lab"), created = span(out[0], "created (UTC)");
  for (std::size_t i = 1; i < out.size(); ++i) {
    const auto c = chars(out[i]);
    EXPECT_NE(c[lab.from], " ") << out[i];
    EXPECT_NE(c[created.from], " ") << out[i];
  }
  EXPECT_NE(out[3].find("bench-in-the-fa…"), std::string::npos) << out[3];
}

TEST(TextTable, CutsToWidthInCharactersAndRefusesBadRows) {
  EXPECT_EQ(cutToWidth("abcdef", 6), "abcdef");
  EXPECT_EQ(cutToWidth("abcdef", 4), "abc…");
  EXPECT_EQ(cutToWidth("ä±µ·ß", 3), "ä±…");
  EXPECT_EQ(displayWidth("ä±…"), 3u);
  TextTable t({{"a"}, {"b", true}});
  EXPECT_THROW(t.addRow({"1"}), std::invalid_argument);
  EXPECT_THROW(TextTable({{"a", false, 0, true}, {"b", false, 0, true}}), std::invalid_argument);
  t.addRow({"xyz", "1"});
  EXPECT_EQ(t.str(), "a   b\nxyz 1\n");
  EXPECT_EQ(t.widths(), (std::vector<std::size_t>{3, 1}));
}

}  // namespace
}  // namespace metabench::cli
