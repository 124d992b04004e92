#include "MJTestbedModule.h"

#include "Modules/ModuleManager.h"

DEFINE_LOG_CATEGORY(LogMJTestbed);

IMPLEMENT_MODULE(FMJTestbedModule, MJTestbed)
