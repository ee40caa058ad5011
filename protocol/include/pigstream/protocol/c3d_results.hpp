// pigstream's results as a C3D file, laid out as Nexus stores its own (docs/formats.md,
// "C3D results"): the markers, then the joint centres (POINT:MODELED_MARKERS), the segment
// frames as Nexus bones (HEDO HEDA HEDL HEDP ..., core/nexus.hpp), and the angles in degrees
// (POINT:ANGLES); the measurements and head offset in PROCESSING; labels "Subject:NAME" when
// a subject is given. Pure functions over values; thread-safe.
#pragma once

#include "pigstream/core/types.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/c3d_write.hpp"

#include <optional>
#include <span>
#include <string>
#include <vector>

namespace pigstream::protocol {

struct ResultsC3dSpec {
  std::string subject;                     // SUBJECTS:NAMES; empty: none
  bool prefix_labels = true;               // labels "subject:NAME" (when `subject` is not empty)
  std::vector<std::string> marker_labels;  // unprefixed marker labels, in file order
  double rate_hz = 100;
  std::int64_t first_frame = 1;
  core::Measurements measurements;        // written to PROCESSING (absent ones are not)
  std::optional<double> head_offset_rad;  // PROCESSING:HeadOffset, radians
  bool head_offset_applied = false;       // PROCESSING:HeadOffsetApplied, 1 or 0
  C3dProcessor processor = C3dProcessor::Intel;
  std::string version;  // MANUFACTURER:VERSION_LABEL
};

// The labels of the outputs, in file order after the markers (unprefixed).
std::vector<std::string> results_output_labels();

C3dLayout results_layout(const ResultsC3dSpec& spec);

// One frame's points: `markers` (one per marker label) followed by the outputs of `k`
// (none valid when `k` is null). Replaces `out`'s contents.
void results_points(std::span<const C3dPoint> markers, const core::Kinematics* k,
                    std::vector<C3dPoint>& out);

// The points of a C3D file that are markers: not in one of its POINT type groups (ANGLES,
// FORCES, MOMENTS, POWERS, SCALARS, REACTIONS, MODELED_MARKERS, or one TYPE_GROUPS names),
// not a bone point (XXXO with XXXA, XXXL and XXXP beside it), not one of pigstream's output
// labels. Indices into the file's points, in file order.
std::vector<std::size_t> c3d_marker_points(const C3dFile& file);

}  // namespace pigstream::protocol
