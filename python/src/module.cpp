// mimu._mimu: the compiled part of the Python package (python/mimu wraps it).
// C++ exceptions arrive as Python exceptions with the same message:
// fusion::ParamError -> mimu.ParamError (a ValueError), io::IoError ->
// mimu.IoError (an OSError), plot::PlotError -> RuntimeError,
// std::invalid_argument -> ValueError, other std::exception -> RuntimeError.
#include <pybind11/pybind11.h>

#include "bindings.hpp"
#include "mimu/fusion/registry.hpp"
#include "mimu/io/recording.hpp"

PYBIND11_MODULE(_mimu, m) {
  namespace pyb = pybind11;
  m.doc() =
      "mimu: wearable magnetic-inertial orientation filters, calibration, readers/writers and "
      "BROAD / Table 2 metrics (compiled core; import mimu).";
  m.attr("__version__") = MIMU_VERSION;
  pyb::register_exception<mimu::fusion::ParamError>(m, "ParamError", PyExc_ValueError);
  pyb::register_exception<mimu::io::IoError>(m, "IoError", PyExc_OSError);
  mimu::py::bind_filters(m);
  mimu::py::bind_io(m);
  mimu::py::bind_calibration(m);
  mimu::py::bind_eval(m);
}
