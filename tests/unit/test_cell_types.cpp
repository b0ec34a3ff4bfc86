// The cell-type registry: every type declares its parameters, lists, methods and predictor, and resolve()
// checks what a specimen gives.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "sim/cells/cell_type.h"
#include "sim/fold/fold_cell.h"
#include "sim/fold/fold_model.h"
#include "sim/spring/spring_cell.h"
#include "sim/spring/spring_model.h"

namespace metabench::sim {
namespace {

CellSpec spec(std::string type, std::string model, std::string material, ParamValues params,
              ParamLists lists) {
  return {
      std::move(type), std::move(model), std::move(material), std::move(params), std::move(lists), "", {}};
}

TEST(CellTypes, RegistryHoldsEveryTypeOnceByName) {
  std::set<std::string> names;
  for (const CellType* t : cellTypes()) {
    EXPECT_TRUE(names.insert(t->name()).second) << t->name();
    EXPECT_EQ(findCellType(t->name()), t);
    EXPECT_FALSE(t->models().empty()) << t->name();
    EXPECT_FALSE(t->methods().empty()) << t->name();
  }
  EXPECT_TRUE(names.count("bistable_spring"));
  EXPECT_TRUE(names.count("fold_row"));
  EXPECT_EQ(findCellType("fold_cell"), nullptr);
  try {
    cellType("fold_cell");
    FAIL() << "expected ParamError";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("known: bistable_spring, fold_row, mechanism"), std::string::npos)
        << e.what();
  }
}

TEST(CellTypes, SpringResolvesDefaultsAndRefusesLists) {
  const CellType& t = cellType("bistable_spring");
  CellSpec s = t.resolve(spec("bistable_spring", "", "PLA", {{"thickness_mm", 0.5}}, {}));
  EXPECT_EQ(s.model, kDefaultSpringModel);
  EXPECT_EQ(s.material, "PLA");  // free text for springs
  EXPECT_DOUBLE_EQ(s.params.at("thickness_mm"), 0.5);
  EXPECT_EQ(s.params.size(), springParamSpecs(kDefaultSpringModel).size());
  EXPECT_THROW(t.resolve(spec("bistable_spring", "", "", {}, {{"thickness_mm", {0.4, 0.5}}})), ParamError);
  EXPECT_THROW(t.resolve(spec("bistable_spring", "no-such-model", "", {}, {})), ParamError);
  EXPECT_THROW(t.resolve(spec("bistable_spring", "", "", {{"no_such_key", 1}}, {})), ParamError);
  EXPECT_FALSE(t.cycle().empty());  // springs can be cycled (durability)
  auto methods = t.methods();
  EXPECT_NE(std::find(methods.begin(), methods.end(), "durability"), methods.end());
}

TEST(CellTypes, SpringPredictorIsTheModelAlongTheStroke) {
  const CellType& t = cellType("bistable_spring");
  CellSpec s = t.resolve(spec("bistable_spring", "", "", {}, {}));
  CellPrediction p = t.predict(s, 0);
  auto model = springModelOf(s);
  EXPECT_DOUBLE_EQ(p.travel_mm, model->travelMm());
  ASSERT_GE(p.push.size(), 100u);
  ASSERT_EQ(p.back.size(), p.push.size());
  EXPECT_DOUBLE_EQ(p.push.front().d_mm, 0);
  EXPECT_DOUBLE_EQ(p.push.back().d_mm, p.travel_mm);
  EXPECT_DOUBLE_EQ(p.back.back().d_mm, 0);
  // The push follows the model from its as-printed state.
  SpringState st;
  EXPECT_NEAR(p.push[10].f_n, model->forceN(p.push[10].d_mm, st), 1e-9);
  EXPECT_DOUBLE_EQ(t.strokeMm(s), model->travelMm());
}

TEST(CellTypes, FoldRowNeedsItsHingeListAndChecksEveryValue) {
  const CellType& t = cellType("fold_row");
  EXPECT_TRUE(t.cycle().empty());  // a folded row does not return by itself
  ASSERT_EQ(t.listParams().size(), 1u);
  EXPECT_EQ(t.listParams()[0].name, kHingeThicknessKey);
  try {
    t.resolve(spec("fold_row", "", "", {}, {}));
    FAIL() << "expected ParamError";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("hinge_thickness_mm' is required"), std::string::npos) << e.what();
  }
  try {
    t.resolve(spec("fold_row", "", "", {}, {{kHingeThicknessKey, {0.6, -0.1, 0.4}}}));
    FAIL() << "expected ParamError";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("hinge_thickness_mm'[1] = -0.1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(t.resolve(spec("fold_row", "", "", {}, {{kHingeThicknessKey, {}}})), ParamError);
  EXPECT_THROW(t.resolve(spec("fold_row", "", "", {}, {{"cell_width_mm", {15, 16}}})), ParamError);
  EXPECT_THROW(t.resolve(spec("fold_row", "", "unobtainium", {}, {{kHingeThicknessKey, {0.6}}})), ParamError);
  // One number for a list key is a row of one cell.
  CellSpec one = t.resolve(spec("fold_row", "", "", {{kHingeThicknessKey, 0.6}}, {}));
  EXPECT_EQ(one.lists.at(kHingeThicknessKey), std::vector<double>{0.6});
  EXPECT_EQ(one.params.count(kHingeThicknessKey), 0u);
  EXPECT_EQ(one.material, kDefaultFoldMaterial);
  EXPECT_EQ(one.model, "fold-row");
}

TEST(CellTypes, FoldRowPredictorGivesTheThesisOrder) {
  const CellType& t = cellType("fold_row");
  CellSpec s = t.resolve(spec("fold_row", "", "ninjaflex", {}, {{kHingeThicknessKey, {0.6, 0.8, 0.4, 1.0}}}));
  CellPrediction p = t.predict(s, 0);
  ASSERT_EQ(p.events.size(), 4u);
  std::vector<int> order;
  for (const auto& e : p.events) order.push_back(e.element);
  EXPECT_EQ(order, (std::vector<int>{2, 0, 1, 3}));
  const FoldRowModel model = foldRowModelOf(s);
  for (const auto& e : p.events) EXPECT_NEAR(e.force_n, model.foldForceN(e.element), 1e-9);
  EXPECT_TRUE(p.back.empty());
  EXPECT_DOUBLE_EQ(p.travel_mm, t.strokeMm(s));
  // A shorter travel cuts the curve and the folds beyond it.
  CellPrediction part = t.predict(s, p.events[1].d_mm + 1e-6);
  EXPECT_EQ(part.events.size(), 2u);
  EXPECT_LE(part.push.back().d_mm, p.events[1].d_mm + 1e-6);
}

TEST(CellTypes, CheckListsNamesTheKey) {
  std::vector<ListParamSpec> specs{{"a_mm", 0.1, 1, ""}};
  EXPECT_NO_THROW(checkLists(specs, {{"a_mm", {0.1, 1}}}));
  EXPECT_THROW(checkLists(specs, {{"a_mm", {0.05}}}), ParamError);
  EXPECT_THROW(checkLists(specs, {{"b_mm", {0.5}}}), ParamError);
}

}  // namespace
}  // namespace metabench::sim
