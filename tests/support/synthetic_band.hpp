// A target band for tests: the middle third of the synthetic subject's left elbow flexion
// over its trial, so that the trial's frames go in and out of it.
#pragma once

#include "pigstream/clients/synthetic.hpp"

#include <algorithm>
#include <cstddef>

namespace pigstream::testing {

struct Band {
  double low = 0, high = 0;
};

inline Band middle_third_of_left_elbow_flexion(const clients::SyntheticSubject& syn) {
  double lo = 1e9, hi = -1e9;
  for (std::size_t i = 0; i < syn.trial_frame_count(); ++i) {
    const double f = syn.trial_pose(i).elbow_flexion_deg[0];
    lo = std::min(lo, f);
    hi = std::max(hi, f);
  }
  return {lo + (hi - lo) / 3, hi - (hi - lo) / 3};
}

}  // namespace pigstream::testing
