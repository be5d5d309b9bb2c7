// The component types of the test FMU binaries (tests/fmu/gpmpc_test_fmi{2,3}.so): the
// built-in ones plus `failing_step`, whose doStep fails on purpose, and
// `resource_reader`, which reads a file from its resource directory.

#include <fstream>
#include <string>

#include "components/error.hpp"
#include "components/fmi/exported_instance.hpp"
#include "controllers/builtin_components.hpp"

namespace gpmpc::test {

/// y = u, until do_step reaches fail_time [s], which throws.
class FailingStep final : public Component {
 public:
  explicit FailingStep(std::string name) : Component(std::move(name)) {
    declare("fail_time", &fail_time_, Causality::parameter, Variability::fixed, "s", "time of the failure");
    declare("u", &u_, Causality::input, Variability::continuous, "", "input");
    declare("y", &y_, Causality::output, Variability::continuous, "", "the input of the last step");
  }
  [[nodiscard]] std::string_view type_name() const override { return "failing_step"; }

 protected:
  void on_exit_initialization() override { y_ = u_; }
  void on_do_step(double t, double /*h*/) override {
    if (t >= fail_time_) {
      throw Error(ErrorCode::component_error, instance_name() + ": deliberate failure at t = " + format_real(t));
    }
    y_ = u_;
  }

 private:
  double fail_time_ = 0.5;
  double u_ = 0;
  double y_ = 0;
};

/// Output `value`: the number in the file `file` of its resource directory.
class ResourceReader final : public Component {
 public:
  explicit ResourceReader(std::string name) : Component(std::move(name)) {
    declare("file", &file_, Causality::parameter, Variability::fixed, "file name in the resource directory");
    declare("value", &value_, Causality::output, Variability::discrete, "", "the number in the file");
  }
  [[nodiscard]] std::string_view type_name() const override { return "resource_reader"; }

 protected:
  void on_enter_initialization() override {
    const auto path = resource_directory() / file_;
    std::ifstream in(path);
    require(static_cast<bool>(in >> value_), ErrorCode::io_error, "cannot read a number from '" + path.string() + "'");
  }
  void on_do_step(double, double) override {}

 private:
  std::string file_ = "value.txt";
  double value_ = 0;
};

void register_test_types(Registry& registry) {
  register_fmu_exportable_components(registry);
  registry.add({"failing_step", "y = u; doStep fails from fail_time on",
                [](std::string n, const StructuralValues&) { return std::make_unique<FailingStep>(std::move(n)); },
                {}});
  registry.add({"resource_reader", "outputs the number in a resource file",
                [](std::string n, const StructuralValues&) { return std::make_unique<ResourceReader>(std::move(n)); },
                {}});
}

}  // namespace gpmpc::test

namespace gpmpc::fmi {
void register_fmu_types(Registry& registry) { test::register_test_types(registry); }
}  // namespace gpmpc::fmi
