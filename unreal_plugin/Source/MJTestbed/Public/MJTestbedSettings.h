// Project Settings > Plugins > MJTestbed (stored in Config/DefaultGame.ini under
// [/Script/MJTestbed.MJTestbedSettings]).
#pragma once

#include "CoreMinimal.h"
#include "Engine/DeveloperSettings.h"
#include "GameFramework/Actor.h"
#include "MJTestbedTypes.h"
#include "MJTestbedSettings.generated.h"

UCLASS(config = Game, defaultconfig, meta = (DisplayName = "MJTestbed"))
class MJTESTBED_API UMJTestbedSettings : public UDeveloperSettings
{
	GENERATED_BODY()

public:
	UMJTestbedSettings();

	virtual FName GetContainerName() const override { return TEXT("Project"); }
	virtual FName GetCategoryName() const override { return TEXT("Plugins"); }
	virtual FName GetSectionName() const override { return TEXT("MJTestbed"); }

	// ------------------------------------------------------------------ receiver (UDP 3000)

	/** Start the manifest receiver when the game instance starts. */
	UPROPERTY(config, EditAnywhere, Category = "Receiver")
	bool bEnableReceiver = true;

	/** Address to bind; loopback by default (use 0.0.0.0 to listen on every interface). */
	UPROPERTY(config, EditAnywhere, Category = "Receiver")
	FString ListenAddress = TEXT("127.0.0.1");

	/** UDP port of the ScenarioManifest stream. */
	UPROPERTY(config, EditAnywhere, Category = "Receiver", meta = (ClampMin = "0", ClampMax = "65535"))
	int32 ListenPort = 3000;

	/** Kernel receive buffer, bytes (absorbs bursts while the game thread is busy). */
	UPROPERTY(config, EditAnywhere, Category = "Receiver", meta = (ClampMin = "65536"))
	int32 ReceiveBufferBytes = 4 * 1024 * 1024;

	/** Manifests waiting for the game thread beyond this are dropped and counted (queue_full). */
	UPROPERTY(config, EditAnywhere, Category = "Receiver", meta = (ClampMin = "1"))
	int32 MaxQueuedManifests = 1024;

	/** Unreal's Json module, or the core's strict parser (same verdicts as the Python ICD). */
	UPROPERTY(config, EditAnywhere, Category = "Receiver")
	EMJTestbedJsonParser JsonParser = EMJTestbedJsonParser::UnrealJson;

	// ------------------------------------------------------------------ actors

	/** Actor spawned for an entity whose kind has no entry in EntityClassByKind. */
	UPROPERTY(config, EditAnywhere, Category = "Actors")
	TSoftClassPtr<AActor> DefaultEntityClass;

	/** Actor class per entity kind (e.g. a tracked-vehicle Blueprint). */
	UPROPERTY(config, EditAnywhere, Category = "Actors")
	TMap<EMJTestbedEntityKind, TSoftClassPtr<AActor>> EntityClassByKind;

	/** How far behind the newest manifest actors are drawn, milliseconds (~100 ms). */
	UPROPERTY(config, EditAnywhere, Category = "Actors", meta = (ClampMin = "0", Units = "ms"))
	float InterpolationDelayMs = 100.f;

	/** Furthest past the newest sample that motion is extrapolated before holding, ms. */
	UPROPERTY(config, EditAnywhere, Category = "Actors", meta = (ClampMin = "0", Units = "ms"))
	float MaxExtrapolationMs = 250.f;

	/** Samples kept per entity. */
	UPROPERTY(config, EditAnywhere, Category = "Actors", meta = (ClampMin = "2"))
	int32 BufferCapacity = 64;

	/** ENU point (metres) placed at the UE origin; set it near the map centre. */
	UPROPERTY(config, EditAnywhere, Category = "Actors")
	FVector WorldOriginEnuM = FVector::ZeroVector;

	// ------------------------------------------------------------------ environment

	/** Rotate a directional light from sun_azimuth_deg / sun_elevation_deg. */
	UPROPERTY(config, EditAnywhere, Category = "Environment")
	bool bDriveSun = true;

	/** Tag of the directional light to drive; empty = the first ADirectionalLight found. */
	UPROPERTY(config, EditAnywhere, Category = "Environment")
	FName SunActorTag;

	/** Set the exponential height fog density from fog_density. */
	UPROPERTY(config, EditAnywhere, Category = "Environment")
	bool bDriveFog = true;

	/** Tag of the fog actor; empty = the first AExponentialHeightFog found. */
	UPROPERTY(config, EditAnywhere, Category = "Environment")
	FName FogActorTag;

	/** UE FogDensity when the ICD fog_density is 0. */
	UPROPERTY(config, EditAnywhere, Category = "Environment", meta = (ClampMin = "0"))
	float FogDensityAtClear = 0.002f;

	/** UE FogDensity when the ICD fog_density is 1 (UE's slider tops out at 0.05). */
	UPROPERTY(config, EditAnywhere, Category = "Environment", meta = (ClampMin = "0"))
	float FogDensityAtOpaque = 0.05f;

	// ------------------------------------------------------------------ Chaos mode (UDP 3001)

	/**
	 * Chaos mode: actors are placed from the manifest when spawned and then left to Chaos physics;
	 * each new manifest tick is answered with a TelemetryPacket (source CHAOS) on UDP 3001.
	 */
	UPROPERTY(config, EditAnywhere, Category = "Chaos Mode")
	bool bChaosMode = false;

	UPROPERTY(config, EditAnywhere, Category = "Chaos Mode")
	FString TelemetryHost = TEXT("127.0.0.1");

	UPROPERTY(config, EditAnywhere, Category = "Chaos Mode", meta = (ClampMin = "1", ClampMax = "65535"))
	int32 TelemetryPort = 3001;
};
