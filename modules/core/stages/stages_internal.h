#pragma once

#include "percept/pipeline/stage.h"

namespace percept::stages {

pipeline::StageDef ImportImagesStage();
pipeline::StageDef ImportModelStage();
pipeline::StageDef ExportStage();
pipeline::StageDef EvaluateStage();

}  // namespace percept::stages
