#include "MJTestbedTelemetrySubsystem.h"

#include "Common/UdpSocketBuilder.h"
#include "MJTestbedConversions.h"
#include "MJTestbedModule.h"
#include "MJTestbedSettings.h"
#include "SocketSubsystem.h"
#include "Sockets.h"
#include "mjt/telemetry.hpp"

void UMJTestbedTelemetrySubsystem::Initialize(FSubsystemCollectionBase& Collection)
{
	Super::Initialize(Collection);
	const UMJTestbedSettings* Settings = GetDefault<UMJTestbedSettings>();
	if (Settings->bChaosMode)
	{
		Open(Settings->TelemetryHost, Settings->TelemetryPort);
	}
}

void UMJTestbedTelemetrySubsystem::Deinitialize()
{
	Close();
	Super::Deinitialize();
}

bool UMJTestbedTelemetrySubsystem::Open(const FString& Host, int32 Port)
{
	Close();
	ISocketSubsystem* Sockets = ISocketSubsystem::Get(PLATFORM_SOCKETSUBSYSTEM);
	bool bValid = false;
	TSharedRef<FInternetAddr> Addr = Sockets->CreateInternetAddr();
	Addr->SetIp(*Host, bValid);
	Addr->SetPort(Port);
	if (!bValid || Port < 1 || Port > 65535)
	{
		UE_LOG(LogMJTestbed, Error, TEXT("Telemetry: '%s:%d' is not an IPv4 address and port"), *Host, Port);
		return false;
	}
	Socket = FUdpSocketBuilder(TEXT("MJTestbedTelemetrySender")).AsNonBlocking().Build();
	if (Socket == nullptr)
	{
		UE_LOG(LogMJTestbed, Error, TEXT("Telemetry: cannot create a UDP socket"));
		return false;
	}
	Destination = Addr;
	UE_LOG(LogMJTestbed, Log, TEXT("Telemetry: sending TelemetryPacket to UDP %s:%d"), *Host, Port);
	return true;
}

void UMJTestbedTelemetrySubsystem::Close()
{
	if (Socket != nullptr)
	{
		Socket->Close();
		ISocketSubsystem::Get(PLATFORM_SOCKETSUBSYSTEM)->DestroySocket(Socket);
		Socket = nullptr;
	}
	Destination.Reset();
}

bool UMJTestbedTelemetrySubsystem::SendPacket(const mjt::icd::TelemetryPacket& Packet)
{
	if (Socket == nullptr || !Destination.IsValid())
	{
		return false;
	}
	std::string Wire;
	const mjt::icd::Verdict Verdict = mjt::encode_telemetry_checked(Packet, &Wire);
	int32 BytesSent = 0;
	const bool bSent = Verdict.ok() &&
					   Socket->SendTo(reinterpret_cast<const uint8*>(Wire.data()), static_cast<int32>(Wire.size()), BytesSent, *Destination) &&
					   BytesSent == static_cast<int32>(Wire.size());
	if (bSent)
	{
		++PacketsSent;
		return true;
	}
	++SendErrors;
	if (!bLoggedError)
	{
		bLoggedError = true;
		UE_LOG(LogMJTestbed, Warning, TEXT("Telemetry packet not sent: %s (logged once)"),
			   Verdict.ok() ? TEXT("socket error") : *MJTestbed::FromUtf8(Verdict.error));
	}
	return false;
}
