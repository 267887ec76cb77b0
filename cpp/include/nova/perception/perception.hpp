#pragma once
/// Umbrella header of the perception kernels.

#include "nova/perception/collision_points.hpp"
#include "nova/perception/depth_completion.hpp"
#include "nova/perception/histogram_depth.hpp"
#include "nova/perception/image.hpp"
#include "nova/perception/speckle_filter.hpp"
