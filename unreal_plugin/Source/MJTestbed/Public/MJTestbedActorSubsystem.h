// Actor management subsystem: one actor per manifest entity, drawn InterpolationDelayMs behind
// the stream through the core's interpolation buffer; sun angle and fog from EnvironmentState;
// in Chaos mode, a TelemetryPacket back for every new manifest tick.
#pragma once

#include "CoreMinimal.h"
#include "MJTestbedReceiverSubsystem.h"
#include "MJTestbedTypes.h"
#include "Subsystems/WorldSubsystem.h"
#include "mjt/coords.hpp"
#include "mjt/entity_mirror.hpp"

#include <string>

#include "MJTestbedActorSubsystem.generated.h"

class ADirectionalLight;
class AExponentialHeightFog;

DECLARE_DYNAMIC_MULTICAST_DELEGATE_TwoParams(FMJTestbedEntityEvent, const FString&, EntityId, AActor*, Actor);

UCLASS()
class MJTESTBED_API UMJTestbedActorSubsystem : public UTickableWorldSubsystem
{
	GENERATED_BODY()

public:
	virtual void Initialize(FSubsystemCollectionBase& Collection) override;
	virtual void Deinitialize() override;
	virtual void Tick(float DeltaTime) override;
	virtual TStatId GetStatId() const override;

	/** The actor mirroring entity Id, or null. */
	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	AActor* FindEntityActor(const FString& Id) const;

	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	TArray<FString> GetEntityIds() const;

	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	FMJTestbedEnvironment GetEnvironment() const { return Environment; }

	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	FString GetScenarioId() const;

	/** Newest kernel tick applied (-1 before the first manifest). */
	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	int64 GetNewestTick() const;

	UPROPERTY(BlueprintAssignable, Category = "MJTestbed")
	FMJTestbedEntityEvent OnEntitySpawned;

	UPROPERTY(BlueprintAssignable, Category = "MJTestbed")
	FMJTestbedEntityEvent OnEntityRemoved;

protected:
	/** Game and PIE worlds only (no editor or preview worlds). */
	virtual bool DoesSupportWorldType(const EWorldType::Type WorldType) const override;

private:
	struct FEntityActor
	{
		TWeakObjectPtr<AActor> Actor;
		std::string CoreId;
	};

	void ApplyManifest(const FMJTestbedQueuedManifest& Item);
	AActor* SpawnEntityActor(const mjt::icd::EntityState& Entity);
	void RemoveEntityActor(const FString& Id);
	void UpdateActorPoses(double RenderSimTime);
	void ApplyEnvironment(const mjt::icd::EnvironmentState& Env);
	void SendChaosTelemetry(const mjt::icd::ScenarioManifest& Manifest);
	UClass* ResolveClass(EMJTestbedEntityKind Kind);
	FMJTestbedEntityInfo MakeInfo(const mjt::icd::EntityState& Entity, int64 Tick) const;

	TUniquePtr<mjt::EntityMirror> Mirror;
	mjt::CoordinateFrame Frame;
	TMap<FString, FEntityActor> Actors;
	TMap<EMJTestbedEntityKind, TWeakObjectPtr<UClass>> ClassCache;
	TArray<FMJTestbedQueuedManifest> Pending;
	FMJTestbedEnvironment Environment;
	TWeakObjectPtr<ADirectionalLight> Sun;
	TWeakObjectPtr<AExponentialHeightFog> Fog;
	bool bChaosMode = false;
	bool bWarnedSun = false;
	bool bWarnedFog = false;
};
