// Add to a Chaos-simulated vehicle actor so that Chaos mode reports its slip, hull contacts and
// wheel contacts; pose and velocity are read from the actor itself.
#pragma once

#include "CoreMinimal.h"
#include "Components/ActorComponent.h"
#include "MJTestbedTypes.h"
#include "MJTestbedTelemetryComponent.generated.h"

UCLASS(ClassGroup = (MJTestbed), meta = (BlueprintSpawnableComponent))
class MJTESTBED_API UMJTestbedTelemetryComponent : public UActorComponent
{
	GENERATED_BODY()

public:
	UMJTestbedTelemetryComponent();

	/** Update these from the vehicle simulation (Blueprint or C++) every physics tick. */
	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed")
	FMJTestbedVehicleTelemetry Telemetry;
};
