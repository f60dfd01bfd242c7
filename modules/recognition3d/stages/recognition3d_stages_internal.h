// Private to percept_recognition3d_stages: the stage definitions.
#pragma once

#include "percept/pipeline/stage.h"

namespace percept::stages {

pipeline::StageDef Keypoints3dStage();
pipeline::StageDef Descriptors3dStage();

}  // namespace percept::stages
