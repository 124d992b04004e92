#include "MJTestbedEntityActor.h"

#include "Components/StaticMeshComponent.h"

AMJTestbedEntityActor::AMJTestbedEntityActor()
{
	PrimaryActorTick.bCanEverTick = false;
	Mesh = CreateDefaultSubobject<UStaticMeshComponent>(TEXT("Mesh"));
	Mesh->SetMobility(EComponentMobility::Movable);
	Mesh->SetCollisionEnabled(ECollisionEnabled::QueryOnly);
	RootComponent = Mesh;
}

void AMJTestbedEntityActor::ApplyEntityState(const FMJTestbedEntityInfo& Info)
{
	Entity = Info;
	OnEntityStateUpdated(Info);
}
