// Blueprint-visible mirrors of the ICD types (bridge/schemas) that actors and UI need.
#pragma once

#include "CoreMinimal.h"
#include "MJTestbedTypes.generated.h"

/** EntityState.kind. */
UENUM(BlueprintType)
enum class EMJTestbedEntityKind : uint8
{
	TrackedVehicle,
	WheeledVehicle,
	SupplyDepot,
	Threat,
	Obstacle,
	Waypoint,
	Goal,
	ForeignEntity,  // another simulation's entity (DIS); same order as mjt::icd::EntityKind
};

/** EntityState.status (OperationalStatus). */
UENUM(BlueprintType)
enum class EMJTestbedStatus : uint8
{
	Nominal,
	Critical,
	Resupplying,
	Disabled,
};

/** EnvironmentState.threat_level. */
UENUM(BlueprintType)
enum class EMJTestbedThreatLevel : uint8
{
	Low,
	Elevated,
	High,
};

/** Which parser turns datagrams into JSON before the core validates them. */
UENUM()
enum class EMJTestbedJsonParser : uint8
{
	/** Unreal's Json module (FJsonSerializer), converted to the core's JSON tree. */
	UnrealJson,
	/** The core's strict parser: verdicts identical to mjtestbed's Python receivers. */
	CoreStrict,
};

/** The newest logistics state of one entity (positions are interpolated separately). */
USTRUCT(BlueprintType)
struct MJTESTBED_API FMJTestbedEntityInfo
{
	GENERATED_BODY()

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	FString Id;

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	EMJTestbedEntityKind Kind = EMJTestbedEntityKind::TrackedVehicle;

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	EMJTestbedStatus Status = EMJTestbedStatus::Nominal;

	/** Fuel, percent [0, 100]. */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	float FuelPct = 100.f;

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	int64 Ammo = 0;

	/** Velocity in UE axes, cm/s (converted from ENU m/s). */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	FVector VelocityCmPerS = FVector::ZeroVector;

	/** Kernel tick of this state. */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	int64 Tick = 0;
};

/** Environment of the newest manifest. */
USTRUCT(BlueprintType)
struct MJTESTBED_API FMJTestbedEnvironment
{
	GENERATED_BODY()

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	float TimeOfDayH = 12.f;

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	float VisibilityM = 10000.f;

	/** ICD fog density, dimensionless [0, 1]. */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	float FogDensity = 0.f;

	/** Degrees clockwise from north. */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	float SunAzimuthDeg = 0.f;

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	float SunElevationDeg = 45.f;

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	EMJTestbedThreatLevel ThreatLevel = EMJTestbedThreatLevel::Low;
};

/** Receiver counters (drop reasons are the ICD's DropReason names). */
USTRUCT(BlueprintType)
struct MJTESTBED_API FMJTestbedReceiverStats
{
	GENERATED_BODY()

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	int64 Datagrams = 0;

	/** Datagrams that were parts of fragmented manifests (ICD 1.1). */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	int64 Parts = 0;

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	int64 Accepted = 0;

	/** All refused datagrams, parts and incomplete manifests (malformed, invalid, oversized, queue overflow). */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	int64 Malformed = 0;

	/** reason -> count: oversized, non_utf8, truncated, malformed_json, nan, version, schema_invalid, stale, duplicate,
	 *  bad_part, incomplete, digest, queue_full. */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	TMap<FString, int64> DroppedByReason;

	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	int32 BoundPort = 0;
};

/**
 * What a Chaos-simulated vehicle reports besides its pose and velocity. Fill it from your vehicle
 * (e.g. a Chaos wheeled vehicle's wheel states) through UMJTestbedTelemetryComponent.
 */
USTRUCT(BlueprintType)
struct MJTESTBED_API FMJTestbedVehicleTelemetry
{
	GENERATED_BODY()

	/** Left track (or left wheels) slip ratio, [0, 1]. */
	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed", meta = (ClampMin = "0", ClampMax = "1"))
	float SlipLeft = 0.f;

	/** Right track slip ratio, [0, 1]. */
	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed", meta = (ClampMin = "0", ClampMax = "1"))
	float SlipRight = 0.f;

	/** Terrain slope under the vehicle, degrees; negative = use the hull tilt. */
	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed")
	float SlopeDeg = -1.f;

	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed", meta = (ClampMin = "0"))
	int32 HullCollisionCount = 0;

	/** Largest hull contact normal force, newtons. */
	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed", meta = (ClampMin = "0"))
	float HullMaxForceN = 0.f;

	/** Names of what the hull touches (at most 32 are sent, each at most 64 characters). */
	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed")
	TArray<FString> HullCollisionGeoms;

	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed", meta = (ClampMin = "0"))
	int32 WheelContacts = 0;

	UPROPERTY(EditAnywhere, BlueprintReadWrite, Category = "MJTestbed")
	bool bImmobilised = false;
};
