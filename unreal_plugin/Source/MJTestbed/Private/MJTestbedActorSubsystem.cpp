#include "MJTestbedActorSubsystem.h"

#include "Components/ExponentialHeightFogComponent.h"
#include "Engine/DirectionalLight.h"
#include "Engine/ExponentialHeightFog.h"
#include "Engine/GameInstance.h"
#include "Engine/World.h"
#include "EngineUtils.h"
#include "HAL/PlatformTime.h"
#include "MJTestbedConversions.h"
#include "MJTestbedEntityActor.h"
#include "MJTestbedModule.h"
#include "MJTestbedSettings.h"
#include "MJTestbedTelemetryComponent.h"
#include "MJTestbedTelemetrySubsystem.h"
#include "mjt/telemetry.hpp"

bool UMJTestbedActorSubsystem::DoesSupportWorldType(const EWorldType::Type WorldType) const
{
	return WorldType == EWorldType::Game || WorldType == EWorldType::PIE;
}

void UMJTestbedActorSubsystem::Initialize(FSubsystemCollectionBase& Collection)
{
	Super::Initialize(Collection);
	const UMJTestbedSettings* Settings = GetDefault<UMJTestbedSettings>();
	mjt::MirrorConfig Config;
	Config.clock.delay_s = FMath::Max(0.0, static_cast<double>(Settings->InterpolationDelayMs) / 1000.0);
	Config.buffer.max_extrapolation_s = FMath::Max(0.0, static_cast<double>(Settings->MaxExtrapolationMs) / 1000.0);
	Config.buffer.capacity = static_cast<size_t>(FMath::Max(2, Settings->BufferCapacity));
	Mirror = MakeUnique<mjt::EntityMirror>(Config);
	Frame.origin_enu_m = MJTestbed::ToCore(Settings->WorldOriginEnuM);
	bChaosMode = Settings->bChaosMode;
}

void UMJTestbedActorSubsystem::Deinitialize()
{
	// The world is going away with its actors; only forget them.
	Actors.Reset();
	Mirror.Reset();
	Super::Deinitialize();
}

TStatId UMJTestbedActorSubsystem::GetStatId() const
{
	RETURN_QUICK_DECLARE_CYCLE_STAT(UMJTestbedActorSubsystem, STATGROUP_Tickables);
}

void UMJTestbedActorSubsystem::Tick(float DeltaTime)
{
	UWorld* World = GetWorld();
	UGameInstance* GameInstance = World ? World->GetGameInstance() : nullptr;
	UMJTestbedReceiverSubsystem* Receiver = GameInstance ? GameInstance->GetSubsystem<UMJTestbedReceiverSubsystem>() : nullptr;
	if (Receiver == nullptr || !Mirror.IsValid())
	{
		return;
	}
	Pending.Reset();
	Receiver->DrainManifests(Pending);
	for (const FMJTestbedQueuedManifest& Item : Pending)
	{
		ApplyManifest(Item);
	}
	if (!Mirror->has_stream())
	{
		return;
	}
	// Same clock as the receive thread's arrival stamps.
	const double RenderSimTime = Mirror->render_time(FPlatformTime::Seconds());
	if (!bChaosMode)
	{
		UpdateActorPoses(RenderSimTime);
	}
}

void UMJTestbedActorSubsystem::ApplyManifest(const FMJTestbedQueuedManifest& Item)
{
	const mjt::icd::ScenarioManifest& M = *Item.Manifest;
	const mjt::ApplyResult Result = Mirror->apply(M, Item.ArrivalSeconds);
	for (const std::string& Id : Result.removed)
	{
		RemoveEntityActor(MJTestbed::FromUtf8(Id));
	}
	for (const std::string& Id : Result.spawned)
	{
		for (const mjt::icd::EntityState& E : M.entities)
		{
			if (E.id == Id)
			{
				SpawnEntityActor(E);
				break;
			}
		}
	}
	if (!Result.applied || Result.stale)
	{
		return;
	}
	for (const mjt::icd::EntityState& E : M.entities)
	{
		if (const FEntityActor* Entry = Actors.Find(MJTestbed::FromUtf8(E.id)))
		{
			if (AMJTestbedEntityActor* EntityActor = Cast<AMJTestbedEntityActor>(Entry->Actor.Get()))
			{
				EntityActor->ApplyEntityState(MakeInfo(E, M.header.tick));
			}
		}
	}
	ApplyEnvironment(M.environment);
	if (bChaosMode)
	{
		SendChaosTelemetry(M);
	}
}

FMJTestbedEntityInfo UMJTestbedActorSubsystem::MakeInfo(const mjt::icd::EntityState& E, int64 Tick) const
{
	FMJTestbedEntityInfo Info;
	Info.Id = MJTestbed::FromUtf8(E.id);
	Info.Kind = MJTestbed::ToUnreal(E.kind);
	Info.Status = MJTestbed::ToUnreal(E.status);
	Info.FuelPct = static_cast<float>(E.fuel_pct);
	Info.Ammo = E.ammo;
	Info.VelocityCmPerS = MJTestbed::ToFVector(mjt::enu_to_ue_vector(E.velocity_mps));
	Info.Tick = Tick;
	return Info;
}

UClass* UMJTestbedActorSubsystem::ResolveClass(EMJTestbedEntityKind Kind)
{
	if (const TWeakObjectPtr<UClass>* Cached = ClassCache.Find(Kind))
	{
		if (Cached->IsValid())
		{
			return Cached->Get();
		}
	}
	const UMJTestbedSettings* Settings = GetDefault<UMJTestbedSettings>();
	UClass* Class = nullptr;
	if (const TSoftClassPtr<AActor>* PerKind = Settings->EntityClassByKind.Find(Kind))
	{
		Class = PerKind->LoadSynchronous();
	}
	if (Class == nullptr)
	{
		Class = Settings->DefaultEntityClass.LoadSynchronous();
	}
	if (Class == nullptr)
	{
		Class = AMJTestbedEntityActor::StaticClass();
	}
	ClassCache.Add(Kind, Class);
	return Class;
}

AActor* UMJTestbedActorSubsystem::SpawnEntityActor(const mjt::icd::EntityState& E)
{
	UWorld* World = GetWorld();
	if (World == nullptr)
	{
		return nullptr;
	}
	const FVector Location = MJTestbed::ToFVector(mjt::enu_to_ue_position(E.position_m, Frame));
	const FQuat Rotation = MJTestbed::ToFQuat(mjt::enu_to_ue_rotation(E.quat_wxyz));
	FActorSpawnParameters Params;
	Params.SpawnCollisionHandlingOverride = ESpawnActorCollisionHandlingMethod::AlwaysSpawn;
	AActor* Actor = World->SpawnActor<AActor>(ResolveClass(MJTestbed::ToUnreal(E.kind)), FTransform(Rotation, Location), Params);
	if (Actor == nullptr)
	{
		UE_LOG(LogMJTestbed, Warning, TEXT("Could not spawn an actor for entity '%s'"), *MJTestbed::FromUtf8(E.id));
		return nullptr;
	}
	const FString Id = MJTestbed::FromUtf8(E.id);
#if WITH_EDITOR
	Actor->SetActorLabel(FString::Printf(TEXT("MJT_%s"), *Id));
#endif
	Actor->Tags.Add(TEXT("MJTestbed"));
	Actors.Add(Id, FEntityActor{Actor, E.id});
	OnEntitySpawned.Broadcast(Id, Actor);
	return Actor;
}

void UMJTestbedActorSubsystem::RemoveEntityActor(const FString& Id)
{
	FEntityActor Entry;
	if (!Actors.RemoveAndCopyValue(Id, Entry))
	{
		return;
	}
	AActor* Actor = Entry.Actor.Get();
	OnEntityRemoved.Broadcast(Id, Actor);
	if (Actor != nullptr)
	{
		Actor->Destroy();
	}
}

void UMJTestbedActorSubsystem::UpdateActorPoses(double RenderSimTime)
{
	for (const TPair<FString, FEntityActor>& Pair : Actors)
	{
		AActor* Actor = Pair.Value.Actor.Get();
		if (Actor == nullptr)
		{
			continue;
		}
		const mjt::PoseQuery Q = Mirror->pose(Pair.Value.CoreId, RenderSimTime);
		if (Q.mode == mjt::SampleMode::Empty)
		{
			continue;
		}
		const FVector Location = MJTestbed::ToFVector(mjt::enu_to_ue_position(Q.position_m, Frame));
		const FQuat Rotation = MJTestbed::ToFQuat(mjt::enu_to_ue_rotation(Q.rotation));
		Actor->SetActorLocationAndRotation(Location, Rotation, false, nullptr, ETeleportType::TeleportPhysics);
	}
}

void UMJTestbedActorSubsystem::ApplyEnvironment(const mjt::icd::EnvironmentState& Env)
{
	Environment.TimeOfDayH = static_cast<float>(Env.time_of_day_h);
	Environment.VisibilityM = static_cast<float>(Env.visibility_m);
	Environment.FogDensity = static_cast<float>(Env.fog_density);
	Environment.SunAzimuthDeg = static_cast<float>(Env.sun_azimuth_deg);
	Environment.SunElevationDeg = static_cast<float>(Env.sun_elevation_deg);
	Environment.ThreatLevel = MJTestbed::ToUnreal(Env.threat_level);

	const UMJTestbedSettings* Settings = GetDefault<UMJTestbedSettings>();
	UWorld* World = GetWorld();
	if (World == nullptr)
	{
		return;
	}
	if (Settings->bDriveSun)
	{
		if (!Sun.IsValid())
		{
			for (TActorIterator<ADirectionalLight> It(World); It; ++It)
			{
				if (Settings->SunActorTag.IsNone() || It->ActorHasTag(Settings->SunActorTag))
				{
					Sun = *It;
					break;
				}
			}
		}
		if (ADirectionalLight* Light = Sun.Get())
		{
			if (!Light->IsRootComponentMovable() && !bWarnedSun)
			{
				bWarnedSun = true;
				UE_LOG(LogMJTestbed, Warning, TEXT("Directional light '%s' is not Movable; set its Mobility to Movable so the sun angle can follow the manifest"), *Light->GetName());
			}
			// The light shines along its +X: from the sun towards the ground (see core/coords.hpp).
			const mjt::UeRotator R = mjt::sun_light_rotator(Env.sun_azimuth_deg, Env.sun_elevation_deg);
			Light->SetActorRotation(FRotator(R.pitch_deg, R.yaw_deg, R.roll_deg));
		}
	}
	if (Settings->bDriveFog)
	{
		if (!Fog.IsValid())
		{
			for (TActorIterator<AExponentialHeightFog> It(World); It; ++It)
			{
				if (Settings->FogActorTag.IsNone() || It->ActorHasTag(Settings->FogActorTag))
				{
					Fog = *It;
					break;
				}
			}
		}
		if (AExponentialHeightFog* FogActor = Fog.Get())
		{
			if (UExponentialHeightFogComponent* Component = FogActor->GetComponent())
			{
				const float Density = FMath::Lerp(Settings->FogDensityAtClear, Settings->FogDensityAtOpaque, static_cast<float>(Env.fog_density));
				Component->SetFogDensity(Density);
			}
		}
		else if (!bWarnedFog)
		{
			bWarnedFog = true;
			UE_LOG(LogMJTestbed, Warning, TEXT("No ExponentialHeightFog in the level; fog_density is not shown"));
		}
	}
}

void UMJTestbedActorSubsystem::SendChaosTelemetry(const mjt::icd::ScenarioManifest& M)
{
	UWorld* World = GetWorld();
	UGameInstance* GameInstance = World ? World->GetGameInstance() : nullptr;
	UMJTestbedTelemetrySubsystem* Sender = GameInstance ? GameInstance->GetSubsystem<UMJTestbedTelemetrySubsystem>() : nullptr;
	if (Sender == nullptr || !Sender->IsOpen())
	{
		return;
	}
	mjt::icd::TelemetryPacket Packet;
	Packet.header.scenario_id = M.header.scenario_id;
	Packet.header.tick = M.header.tick;
	Packet.header.sim_time_s = M.header.sim_time_s;
	Packet.source = mjt::icd::TelemetrySource::Chaos;
	for (const mjt::icd::EntityState& E : M.entities)
	{
		if (E.kind != mjt::icd::EntityKind::TrackedVehicle && E.kind != mjt::icd::EntityKind::WheeledVehicle)
		{
			continue;
		}
		const FEntityActor* Entry = Actors.Find(MJTestbed::FromUtf8(E.id));
		AActor* Actor = Entry ? Entry->Actor.Get() : nullptr;
		if (Actor == nullptr)
		{
			continue;
		}
		// Chaos owns the pose: read it back and convert UE centimetres to ENU metres.
		const mjt::Vec3 Position = mjt::ue_to_enu_position(MJTestbed::ToCore(Actor->GetActorLocation()), Frame);
		const mjt::Quat Rotation = mjt::ue_to_enu_rotation(MJTestbed::ToCore(Actor->GetActorQuat()));
		const mjt::Vec3 Velocity = mjt::ue_to_enu_vector(MJTestbed::ToCore(Actor->GetVelocity()));
		const UMJTestbedTelemetryComponent* Extra = Actor->FindComponentByClass<UMJTestbedTelemetryComponent>();
		mjt::icd::EntityTelemetry T = mjt::telemetry_from_pose(E.id, Position, Rotation, Velocity, Extra ? Extra->Telemetry.SlopeDeg : -1.0);
		if (Extra != nullptr)
		{
			const FMJTestbedVehicleTelemetry& X = Extra->Telemetry;
			T.slip_left = FMath::Clamp(static_cast<double>(X.SlipLeft), 0.0, 1.0);
			T.slip_right = FMath::Clamp(static_cast<double>(X.SlipRight), 0.0, 1.0);
			T.hull_collision_count = FMath::Max(0, X.HullCollisionCount);
			T.hull_max_force_n = FMath::Max(0.0, static_cast<double>(X.HullMaxForceN));
			for (int32 i = 0; i < X.HullCollisionGeoms.Num() && i < 32; ++i)
			{
				T.hull_collision_geoms.push_back(MJTestbed::ToUtf8(X.HullCollisionGeoms[i].Left(64)));
			}
			T.wheel_contacts = FMath::Max(0, X.WheelContacts);
			T.immobilised = X.bImmobilised;
		}
		Packet.entities.push_back(std::move(T));
	}
	Sender->SendPacket(Packet);
}

AActor* UMJTestbedActorSubsystem::FindEntityActor(const FString& Id) const
{
	const FEntityActor* Entry = Actors.Find(Id);
	return Entry ? Entry->Actor.Get() : nullptr;
}

TArray<FString> UMJTestbedActorSubsystem::GetEntityIds() const
{
	TArray<FString> Ids;
	Actors.GetKeys(Ids);
	return Ids;
}

FString UMJTestbedActorSubsystem::GetScenarioId() const
{
	return Mirror.IsValid() ? MJTestbed::FromUtf8(Mirror->scenario_id()) : FString();
}

int64 UMJTestbedActorSubsystem::GetNewestTick() const
{
	return Mirror.IsValid() ? Mirror->newest_tick() : -1;
}
