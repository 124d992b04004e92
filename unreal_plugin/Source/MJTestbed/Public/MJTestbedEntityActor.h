// Default actor for a manifest entity: a mesh (set one per kind in a Blueprint subclass) and the
// entity's latest logistics state, with a Blueprint event on every update.
#pragma once

#include "CoreMinimal.h"
#include "GameFramework/Actor.h"
#include "MJTestbedTypes.h"
#include "MJTestbedEntityActor.generated.h"

class UStaticMeshComponent;

UCLASS(Blueprintable)
class MJTESTBED_API AMJTestbedEntityActor : public AActor
{
	GENERATED_BODY()

public:
	AMJTestbedEntityActor();

	UPROPERTY(VisibleAnywhere, BlueprintReadOnly, Category = "MJTestbed")
	TObjectPtr<UStaticMeshComponent> Mesh;

	/** The entity's newest state (fuel, status, ...), updated by the actor subsystem. */
	UPROPERTY(BlueprintReadOnly, Category = "MJTestbed")
	FMJTestbedEntityInfo Entity;

	/** Called by UMJTestbedActorSubsystem with each newer state. */
	void ApplyEntityState(const FMJTestbedEntityInfo& Info);

	/** Blueprint hook: react to fuel / status changes (materials, widgets, effects). */
	UFUNCTION(BlueprintImplementableEvent, Category = "MJTestbed")
	void OnEntityStateUpdated(const FMJTestbedEntityInfo& Info);
};
