#include "MJTestbedTelemetryComponent.h"

UMJTestbedTelemetryComponent::UMJTestbedTelemetryComponent()
{
	PrimaryComponentTick.bCanEverTick = false;
}
