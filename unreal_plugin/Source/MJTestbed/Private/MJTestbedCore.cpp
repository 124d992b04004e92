// Compiles the engine-free core (unreal_plugin/core/src) into this module. These are the exact
// sources that `make cpp` builds and tests with CMake; nothing here is a copy.
//
// The core is standard C++17 without exceptions or RTTI; its file-local helpers have distinct
// names so that it also survives Unreal's unity builds.
#include "CoreMinimal.h"

THIRD_PARTY_INCLUDES_START
#include "../../../core/src/json.cpp"
#include "../../../core/src/interpolation.cpp"
#include "../../../core/src/coords.cpp"
#include "../../../core/src/icd.cpp"
#include "../../../core/src/telemetry.cpp"
#include "../../../core/src/entity_mirror.cpp"
THIRD_PARTY_INCLUDES_END
