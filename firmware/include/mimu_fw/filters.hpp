// The filters the node runs, shared by the firmware (which runs, times and
// prints each one) and the host test (which runs the host float build of
// each one on the same input and compares).
//
// Adding a filter is one entry in NodeFilters (plus its #include): it must
// be default-constructible and implement fusion::OrientationFilter<float>;
// its name() labels its output lines.
#pragma once

#include "mimu/fusion/paper_ekf.hpp"
#include "mimu/fusion/robust.hpp"

namespace mimu::fw {

template <typename... Filters>
struct FilterList {};

using NodeFilters = FilterList<fusion::Ekf2<float>, fusion::RobustFilter<float>>;

}  // namespace mimu::fw
