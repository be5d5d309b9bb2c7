#include "controllers/builtin_components.hpp"

#include <tuple>

#include "components/sources.hpp"
#include "controllers/baseline_controllers.hpp"
#include "controllers/lorenz_reference.hpp"
#include "controllers/position_reference.hpp"
#include "plant/quadrotor_component.hpp"

namespace gpmpc {

namespace {
template <class T>
ComponentType make_type(std::string name, std::string summary) {
  return {std::move(name), std::move(summary),
          [](std::string instance, const StructuralValues&) { return std::make_unique<T>(std::move(instance)); },
          {}};
}
/// A type whose constructor reads structural parameters.
template <class T>
ComponentType make_structural_type(std::string name, std::string summary, std::vector<std::string> structural) {
  return {std::move(name), std::move(summary),
          [](std::string instance, const StructuralValues& values) {
            return std::make_unique<T>(std::move(instance), values);
          },
          std::move(structural)};
}
}  // namespace

void register_fmu_exportable_components(Registry& registry) {
  registry.add(make_type<plant::QuadrotorComponent>(
      "quadrotor", "12-state quadrotor plant with rotor saturation, integrated by CVODE"));
  registry.add(make_structural_type<controllers::LorenzReference>(
      "lorenz_reference", "position reference along the Lorenz attractor", {"preview"}));
  registry.add(make_structural_type<controllers::StepReference>(
      "step_reference", "position step (or hover set point) reference", {"preview"}));
  using Curve = controllers::CurveReference;
  for (const auto& [shape, name, summary] :
       {std::tuple{Curve::Shape::circle, "circle_reference", "circle at a top speed, from rest"},
        std::tuple{Curve::Shape::lemniscate, "lemniscate_reference", "figure-8 (Gerono lemniscate) at a top speed"},
        std::tuple{Curve::Shape::helix, "helix_reference", "climbing circle (helix) at a top speed"}}) {
    registry.add({name, summary,
                  [shape = shape](std::string instance, const StructuralValues& values) {  // clang 14: no binding captures
                    return std::make_unique<Curve>(shape, std::move(instance), values);
                  },
                  {"preview"}});
  }
  registry.add(make_type<controllers::BaselineTranslation>(
      "baseline_translation", "discrete PD translation controller: U1 and desired roll/pitch"));
  registry.add(make_type<controllers::BaselineAttitude>(
      "baseline_attitude", "discrete PD attitude controller: U2, U3, U4"));
  registry.add(make_type<GaussianNoise>("gaussian_noise", "six seeded Gaussian white-noise channels"));
  registry.add(make_type<SignalSource>("signal", "sine plus step signal source"));
}

}  // namespace gpmpc
