// nanobind bindings of the realistic plant's per-step work (sheris/plant.hpp), registered from
// cpp/bindings/module.cpp (bind_plant). Python (sheris.sim.plant_core) validates the numbers;
// these check the shapes.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>

#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "sheris/plant.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Array = nb::ndarray<double, nb::numpy, nb::c_contig, nb::device::cpu>;
using ArrayIn = nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu>;

// The plant and the arrays it points into (kept alive as long as it is).
struct PlantCore {
  std::optional<sheris::plant::Plant> core;
  std::vector<Array> arrays;
};

void need(const char* name, size_t size, size_t n) {
  if (size != n)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(n) +
                                " numbers (got " + std::to_string(size) + ")");
}

}  // namespace

void bind_plant(nb::module_& m) {
  nb::class_<PlantCore>(m, "PlantCore", "The realistic plant's per-step work (sheris/plant.hpp).")
      .def("__init__",
           [](PlantCore* self, double timestep, int latency_steps, int delay_steps,
              int hold_steps, double yaw_vmax, double pitch_vmax, std::optional<ArrayIn> coefficients,
              std::optional<ArrayIn> friction, std::optional<ArrayIn> snake,
              std::vector<double> thresholds, std::vector<double> weights,
              std::optional<ArrayIn> count, std::optional<ArrayIn> noise_std) {
             sheris::plant::Config c;
             c.timestep = timestep, c.latency_steps = latency_steps;
             c.delay_steps = delay_steps, c.hold_steps = hold_steps;
             c.snake_vmax[0] = yaw_vmax, c.snake_vmax[1] = pitch_vmax;
             if (coefficients) {
               need("coefficients", coefficients->size(), 7 * 9);
               c.actuators = true;
               for (int i = 0; i < 7; ++i)
                 for (int j = 0; j < 9; ++j) c.coefficients[i][j] = coefficients->data()[9 * i + j];
             }
             if (friction) {
               need("friction", friction->size(), 3 * 3);
               c.friction = true;
               for (int i = 0; i < 3; ++i)
                 for (int j = 0; j < 3; ++j) c.friction_terms[i][j] = friction->data()[3 * i + j];
             }
             if (snake) {  // backlash, linear weight, compliance
               need("snake", snake->size(), 3);
               c.snake = true;
               c.backlash = snake->data()[0], c.linear_weight = snake->data()[1];
               c.compliance = snake->data()[2];
               c.thresholds = std::move(thresholds), c.weights = std::move(weights);
             }
             if (count) {
               need("count", count->size(), 7);
               c.encoders = true;
               for (int i = 0; i < 7; ++i) c.count[i] = count->data()[i];
             }
             if (noise_std) {
               need("noise_std", noise_std->size(), 7);
               c.noise = true;
               for (int i = 0; i < 7; ++i) c.noise_std[i] = noise_std->data()[i];
             }
             new (self) PlantCore();
             self->core.emplace(std::move(c));
           },
           "timestep"_a, "latency_steps"_a, "delay_steps"_a, "hold_steps"_a, "yaw_vmax"_a,
           "pitch_vmax"_a,
           "coefficients"_a.none(), "friction"_a.none(), "snake"_a.none(), "thresholds"_a,
           "weights"_a, "count"_a.none(), "noise_std"_a.none())
      .def("bind",
           [](PlantCore& p, Array q, Array qd, std::optional<Array> load, Array ctrl) {
             need("q", q.size(), 7), need("qd", qd.size(), 7), need("ctrl", ctrl.size(), 7);
             if (load) need("load", load->size(), 2);
             p.arrays = {q, qd, ctrl};
             if (load) p.arrays.push_back(*load);
             p.core->bind({q.data(), qd.data(), load ? load->data() : nullptr, ctrl.data()});
           },
           "q"_a, "qd"_a, "load"_a.none(), "ctrl"_a,
           "Point the plant at the true joints q, qd (7), the snake's load torques (2, N m; "
           "None: no load) and the actuator velocities it writes, ctrl (7).")
      .def("reset",
           [](PlantCore& p, ArrayIn q) {
             need("q", q.size(), 7);
             p.core->reset(q.data());
           },
           "q"_a, "At rest at q (7): nothing pending, the plays relaxed.")
      .def("command",
           [](PlantCore& p, ArrayIn qd) {
             need("qd", qd.size(), 7);
             p.core->command(qd.data());
           },
           "qd"_a, "A velocity command (7), arriving latency_steps from now.")
      .def("drive", [](PlantCore& p) { p.core->drive(); },
           "One physics step: the actuator velocities into ctrl.")
      .def("measure",
           [](const PlantCore& p, std::optional<ArrayIn> z, Array q_out, Array qd_out) {
             need("q_out", q_out.size(), 7), need("qd_out", qd_out.size(), 7);
             if (z) need("z", z->size(), 7);
             p.core->measure(z ? z->data() : nullptr, q_out.data(), qd_out.data());
           },
           "z"_a.none(), "q_out"_a, "qd_out"_a,
           "The measured joints and velocities (7 each) into q_out, qd_out; z: 7 standard "
           "normal draws for the noise.")
      .def_prop_ro("steps", [](const PlantCore& p) { return p.core->steps; })
      .def_prop_ro("gap", [](const PlantCore& p) {
        return std::vector<double>{p.core->gap[0], p.core->gap[1]};
      })
      .def_prop_ro("motor", [](const PlantCore& p) {
        return std::vector<double>{p.core->motor[0], p.core->motor[1]};
      });
}
