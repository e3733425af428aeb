// One registration function per binding file (module.cpp calls them all).
#pragma once

#include <pybind11/pybind11.h>

namespace mimu::py {
void bind_filters(pybind11::module_& m);
void bind_io(pybind11::module_& m);
void bind_calibration(pybind11::module_& m);
void bind_eval(pybind11::module_& m);
}  // namespace mimu::py
