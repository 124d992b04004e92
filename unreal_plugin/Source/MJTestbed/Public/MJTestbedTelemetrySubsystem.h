// Telemetry sender (Chaos mode): TelemetryPacket JSON datagrams to the kernel on UDP 3001.
#pragma once

#include "CoreMinimal.h"
#include "Subsystems/GameInstanceSubsystem.h"
#include "mjt/icd.hpp"
#include "MJTestbedTelemetrySubsystem.generated.h"

class FSocket;
class FInternetAddr;

UCLASS()
class MJTESTBED_API UMJTestbedTelemetrySubsystem : public UGameInstanceSubsystem
{
	GENERATED_BODY()

public:
	virtual void Initialize(FSubsystemCollectionBase& Collection) override;
	virtual void Deinitialize() override;

	/** Open the sender towards Host:Port (IPv4). Called at start when Chaos mode is on. */
	UFUNCTION(BlueprintCallable, Category = "MJTestbed")
	bool Open(const FString& Host, int32 Port);

	UFUNCTION(BlueprintCallable, Category = "MJTestbed")
	void Close();

	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	bool IsOpen() const { return Socket != nullptr; }

	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	int64 GetPacketsSent() const { return PacketsSent; }

	UFUNCTION(BlueprintPure, Category = "MJTestbed")
	int64 GetSendErrors() const { return SendErrors; }

	/**
	 * Validates the packet with the ICD rules (the same ones the kernel's receiver applies),
	 * encodes it and sends it as one datagram. An invalid or oversized packet is not sent.
	 */
	bool SendPacket(const mjt::icd::TelemetryPacket& Packet);

private:
	FSocket* Socket = nullptr;
	TSharedPtr<FInternetAddr> Destination;
	int64 PacketsSent = 0;
	int64 SendErrors = 0;
	bool bLoggedError = false;
};
