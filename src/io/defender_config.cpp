#include "engarde/io/defender_config.hpp"

namespace engarde {

DefenderConfig defender_config(const Scenario& s) {
  return {s.scene, s.camera, s.estimator, s.controller, s.defender};
}

std::unique_ptr<Estimator> make_estimator(const Scenario& s) {
  return make_estimator(s.scene, s.estimator, s.camera);
}

}  // namespace engarde
