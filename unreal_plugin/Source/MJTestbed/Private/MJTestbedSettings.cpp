#include "MJTestbedSettings.h"

#include "MJTestbedEntityActor.h"

UMJTestbedSettings::UMJTestbedSettings()
{
	DefaultEntityClass = AMJTestbedEntityActor::StaticClass();
}
