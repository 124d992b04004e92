// Receiver subsystem: listens for ScenarioManifest datagrams (UDP 3000) on a background thread,
// reassembles manifests sent as numbered parts (ICD 1.1), validates them with the ICD rules of the
// core, and queues them for the game thread.
#pragma once

#include "CoreMinimal.h"
#include "Containers/Queue.h"
#include "HAL/Runnable.h"
#include "MJTestbedTypes.h"
#include "Subsystems/GameInstanceSubsystem.h"
#include "mjt/fragment.hpp"
#include "mjt/icd.hpp"

#include <atomic>

#include "MJTestbedReceiverSubsystem.generated.h"

class FSocket;
class FInternetAddr;
class FRunnableThread;

/** One validated manifest and the FPlatformTime::Seconds() at which it arrived. */
struct FMJTestbedQueuedManifest
{
	TSharedPtr<const mjt::icd::ScenarioManifest, ESPMode::ThreadSafe> Manifest;
	double ArrivalSeconds = 0.0;
};

/** The receive loop: non-blocking socket, Wait() with a 50 ms timeout, drain, reassemble parts,
 *  validate, enqueue; after each drain, manifests missing a part for one period are dropped. */
class FMJTestbedReceiverWorker final : public FRunnable
{
public:
	/** Index of the "queue_full" counter after the core's DropReason values. */
	static constexpr int32 QueueFullIndex = mjt::icd::kDropReasonCount;

	FMJTestbedReceiverWorker(FSocket* InSocket, EMJTestbedJsonParser InParser, int32 InMaxQueued);

	virtual uint32 Run() override;
	virtual void Stop() override { bStopping.store(true); }

	/** Single producer (this thread), single consumer (the game thread). */
	TQueue<FMJTestbedQueuedManifest, EQueueMode::Spsc> Queue;
	std::atomic<int32> Queued{0};
	std::atomic<int64> Datagrams{0};
	std::atomic<int64> Parts{0};
	std::atomic<int64> Accepted{0};
	std::atomic<int64> Dropped[QueueFullIndex + 1];

private:
	void HandleDatagram(const uint8* Data, int32 Size, const FInternetAddr& From);
	void HandleManifest(std::string_view Bytes, std::size_t MaxBytes);
	mjt::icd::Verdict ParseWithUnrealJson(std::string_view Bytes, mjt::icd::ScenarioManifest* Out, std::size_t MaxBytes) const;
	void Drop(int32 ReasonIndex, const std::string& Error);

	FSocket* Socket = nullptr;
	EMJTestbedJsonParser Parser = EMJTestbedJsonParser::UnrealJson;
	int32 MaxQueued = 1024;
	std::atomic<bool> bStopping{false};
	std::atomic<bool> bLogged[QueueFullIndex + 1];
	/** Owned by the receive thread only. */
	mjt::fragment::Reassembler Reassembler;
	std::string Whole;
};

UCLASS()
class MJTESTBED_API UMJTestbedReceiverSubsystem : public UGameInstanceSubsystem
{
	GENERATED_BODY()

public:
	virtual void Initialize(FSubsystemCollectionBase& Collection) override;
	virtual void Deinitialize() override;

	/** Bind Address:Port (UDP) and start the receive thread. Port 0 picks a free port. */
	UFUNCTION(BlueprintCallable, Category = "MJTestbed")
	bool StartListening(const FString& Address, int32 Port);

	UFUNCTION(BlueprintCallable, Category = "MJTestbed")
	void StopListening();

	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	bool IsListening() const { return Worker.IsValid(); }

	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	FMJTestbedReceiverStats GetStats() const;

	/** Game thread only: moves every queued manifest into Out, in arrival order. */
	int32 DrainManifests(TArray<FMJTestbedQueuedManifest>& Out);

private:
	FSocket* Socket = nullptr;
	TUniquePtr<FMJTestbedReceiverWorker> Worker;
	FRunnableThread* Thread = nullptr;
	int32 BoundPort = 0;
};
