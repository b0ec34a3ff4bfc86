// The method table: one line per test method.
#include "daemon/methods/durability_method.h"
#include "daemon/methods/fold_method.h"
#include "daemon/methods/frame_method.h"
#include "daemon/methods/method.h"
#include "daemon/methods/motion_method.h"
#include "daemon/methods/spring_method.h"

namespace metabench::daemon {

const std::vector<std::unique_ptr<Method>>& methods() {
  static const std::vector<std::unique_ptr<Method>> table = [] {
    std::vector<std::unique_ptr<Method>> t;
    t.push_back(std::make_unique<SpringMethod>());
    t.push_back(std::make_unique<DurabilityMethod>());
    t.push_back(std::make_unique<FoldMethod>());
    t.push_back(std::make_unique<MotionMethod>());
    t.push_back(std::make_unique<FrameMethod>());
    return t;
  }();
  return table;
}

const Method* findMethod(const std::string& name) {
  for (const auto& m : methods()) {
    if (m->name() == name) return m.get();
  }
  return nullptr;
}

}  // namespace metabench::daemon
