// MJTestbed module: log category and module interface.
#pragma once

#include "CoreMinimal.h"
#include "Modules/ModuleInterface.h"

MJTESTBED_API DECLARE_LOG_CATEGORY_EXTERN(LogMJTestbed, Log, All);

class FMJTestbedModule : public IModuleInterface
{
public:
	virtual void StartupModule() override {}
	virtual void ShutdownModule() override {}
};
