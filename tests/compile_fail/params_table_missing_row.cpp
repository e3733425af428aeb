// Must not compile: a parameter struct whose table misses a field. CTest
// `params_table_complete` expects the compiler to stop with the table's
// static_assert message.
#include "mimu/fusion/params_table.hpp"

struct TwoFieldParams {
  double gain = 1.0;
  bool enabled = true;  // no row below
};

struct TwoFieldTable {
  using P = TwoFieldParams;
  static constexpr std::array<mimu::fusion::ParamField<P>, 1> fields{{
      {"gain", &P::gain, mimu::fusion::FieldBound::kPositive, "", "a gain"},
  }};
  static_assert(mimu::fusion::detail::table_is_complete(fields),
                "a TwoFieldParams field has no row here");
};

int main() {
  return 0;
}
