#pragma once

#include "percept/pipeline/stage.h"

namespace percept::stages {

pipeline::StageDef FeaturesStage();
pipeline::StageDef MatchingStage();

}  // namespace percept::stages
