// Stage adapters of module recognition3d: recognize_3d, keypoints_3d,
// descriptors_3d. The CLI calls
// RegisterRecognition3dStages once.
#pragma once

#include "percept/core/status.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterRecognition3dStages(pipeline::StageRegistry& registry);

}  // namespace percept::stages
