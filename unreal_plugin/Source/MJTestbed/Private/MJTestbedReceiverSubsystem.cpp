#include "MJTestbedReceiverSubsystem.h"

#include "Common/UdpSocketBuilder.h"
#include "HAL/PlatformTime.h"
#include "HAL/RunnableThread.h"
#include "Interfaces/IPv4/IPv4Address.h"
#include "MJTestbedConversions.h"
#include "MJTestbedModule.h"
#include "MJTestbedSettings.h"
#include "Serialization/JsonReader.h"
#include "Serialization/JsonSerializer.h"
#include "SocketSubsystem.h"
#include "Sockets.h"

namespace
{
const TCHAR* ReasonName(int32 Index)
{
	if (Index == FMJTestbedReceiverWorker::QueueFullIndex)
	{
		return TEXT("queue_full");
	}
	static const TCHAR* Names[] = {TEXT("ok"),		   TEXT("oversized"), TEXT("non_utf8"),	  TEXT("truncated"), TEXT("malformed_json"),
								   TEXT("nan"),		   TEXT("version"),	  TEXT("schema_invalid"), TEXT("stale"),	 TEXT("duplicate"),
								   TEXT("bad_part"), TEXT("incomplete"), TEXT("digest")};
	static_assert(UE_ARRAY_COUNT(Names) == mjt::icd::kDropReasonCount, "one name per core DropReason");
	return (Index >= 0 && Index < static_cast<int32>(UE_ARRAY_COUNT(Names))) ? Names[Index] : TEXT("unknown");
}
}  // namespace

// ------------------------------------------------------------------------------------ worker

FMJTestbedReceiverWorker::FMJTestbedReceiverWorker(FSocket* InSocket, EMJTestbedJsonParser InParser, int32 InMaxQueued)
	: Socket(InSocket)
	, Parser(InParser)
	, MaxQueued(FMath::Max(1, InMaxQueued))
	, Reassembler([this](mjt::icd::DropReason Reason, const std::string& Error) { Drop(static_cast<int32>(Reason), Error); })
{
	for (int32 i = 0; i <= QueueFullIndex; ++i)
	{
		Dropped[i].store(0);
		bLogged[i].store(false);
	}
}

uint32 FMJTestbedReceiverWorker::Run()
{
	// One byte more than the largest valid datagram, so that oversized ones are detected.
	TArray<uint8> Buffer;
	Buffer.SetNumUninitialized(static_cast<int32>(mjt::icd::kMaxDatagramBytes) + 1);
	TSharedRef<FInternetAddr> Sender = ISocketSubsystem::Get(PLATFORM_SOCKETSUBSYSTEM)->CreateInternetAddr();

	while (!bStopping.load())
	{
		// Frame-independent ingestion: block here (never on the game thread) for at most 50 ms so
		// that Stop() is honoured promptly.
		if (!Socket->Wait(ESocketWaitConditions::WaitForRead, FTimespan::FromMilliseconds(50)))
		{
			continue;
		}
		int32 BytesRead = 0;
		// Non-blocking socket: RecvFrom returns with BytesRead == 0 once the queue is drained.
		while (!bStopping.load() && Socket->RecvFrom(Buffer.GetData(), Buffer.Num(), BytesRead, *Sender) && BytesRead > 0)
		{
			HandleDatagram(Buffer.GetData(), BytesRead, *Sender);
		}
		// After draining: parts already queued get their chance before a manifest is overdue.
		Reassembler.expire(FPlatformTime::Seconds());
	}
	return 0;
}

void FMJTestbedReceiverWorker::HandleDatagram(const uint8* Data, int32 Size, const FInternetAddr& From)
{
	Datagrams.fetch_add(1);
	const std::string_view Bytes(reinterpret_cast<const char*>(Data), static_cast<size_t>(Size));
	if (mjt::fragment::is_part(Bytes))
	{
		Parts.fetch_add(1);
		if (Reassembler.feed(Bytes, MJTestbed::ToUtf8(From.ToString(true)), FPlatformTime::Seconds(), &Whole))
		{
			HandleManifest(Whole, mjt::icd::kMaxManifestBytes);
		}
		return;
	}
	HandleManifest(Bytes, mjt::icd::kMaxDatagramBytes);
}

void FMJTestbedReceiverWorker::HandleManifest(std::string_view Bytes, std::size_t MaxBytes)
{
	TSharedPtr<mjt::icd::ScenarioManifest, ESPMode::ThreadSafe> Manifest = MakeShared<mjt::icd::ScenarioManifest, ESPMode::ThreadSafe>();
	const mjt::icd::Verdict Verdict = Parser == EMJTestbedJsonParser::CoreStrict
										  ? mjt::icd::parse_manifest(Bytes, Manifest.Get(), MaxBytes)
										  : ParseWithUnrealJson(Bytes, Manifest.Get(), MaxBytes);
	if (!Verdict.ok())
	{
		Drop(static_cast<int32>(Verdict.reason), Verdict.error);
		return;
	}
	if (Queued.load() >= MaxQueued)
	{
		Drop(QueueFullIndex, "the game thread is not draining the manifest queue");
		return;
	}
	FMJTestbedQueuedManifest Item;
	Item.Manifest = Manifest;
	Item.ArrivalSeconds = FPlatformTime::Seconds();
	Queue.Enqueue(MoveTemp(Item));
	Queued.fetch_add(1);
	Accepted.fetch_add(1);
}

mjt::icd::Verdict FMJTestbedReceiverWorker::ParseWithUnrealJson(std::string_view Bytes, mjt::icd::ScenarioManifest* Out,
																 std::size_t MaxBytes) const
{
	mjt::icd::Verdict V;
	if (Bytes.size() > MaxBytes)
	{
		V.reason = mjt::icd::DropReason::Oversized;
		V.error = "ScenarioManifest: " + std::to_string(Bytes.size()) + " bytes is over the datagram limit";
		return V;
	}
	if (!mjt::json::is_valid_utf8(Bytes))
	{
		V.reason = mjt::icd::DropReason::NonUtf8;
		V.error = "ScenarioManifest: not UTF-8";
		return V;
	}
	FUTF8ToTCHAR Conv(reinterpret_cast<const ANSICHAR*>(Bytes.data()), static_cast<int32>(Bytes.size()));
	const FString Text(Conv.Length(), Conv.Get());
	TSharedRef<TJsonReader<TCHAR>> Reader = TJsonReaderFactory<TCHAR>::Create(Text);
	TSharedPtr<FJsonValue> Root;
	if (!FJsonSerializer::Deserialize(Reader, Root) || !Root.IsValid())
	{
		// Let the core tell why (truncated, malformed_json, or a NaN/Infinity token: nan), so the
		// counters use the ICD's reasons; it refuses whatever FJsonSerializer refused for cause.
		V = mjt::icd::parse_manifest(Bytes, Out, MaxBytes);
		if (V.ok())
		{
			V.reason = mjt::icd::DropReason::MalformedJson;
			V.error = "ScenarioManifest: invalid JSON for FJsonSerializer: " + MJTestbed::ToUtf8(Reader->GetErrorMessage());
		}
		return V;
	}
	return mjt::icd::validate_manifest(MJTestbed::ToCoreJson(Root), Out);
}

void FMJTestbedReceiverWorker::Drop(int32 ReasonIndex, const std::string& Error)
{
	if (ReasonIndex < 0 || ReasonIndex > QueueFullIndex)
	{
		ReasonIndex = static_cast<int32>(mjt::icd::DropReason::SchemaInvalid);
	}
	Dropped[ReasonIndex].fetch_add(1);
	if (!bLogged[ReasonIndex].exchange(true))
	{
		UE_LOG(LogMJTestbed, Warning, TEXT("Dropped %s manifest datagram: %s (logged once per reason)"), ReasonName(ReasonIndex),
			   *MJTestbed::FromUtf8(Error.substr(0, 400)));
	}
}

// ------------------------------------------------------------------------------------ subsystem

void UMJTestbedReceiverSubsystem::Initialize(FSubsystemCollectionBase& Collection)
{
	Super::Initialize(Collection);
	const UMJTestbedSettings* Settings = GetDefault<UMJTestbedSettings>();
	if (Settings->bEnableReceiver)
	{
		StartListening(Settings->ListenAddress, Settings->ListenPort);
	}
}

void UMJTestbedReceiverSubsystem::Deinitialize()
{
	StopListening();
	Super::Deinitialize();
}

bool UMJTestbedReceiverSubsystem::StartListening(const FString& Address, int32 Port)
{
	StopListening();
	FIPv4Address Ip;
	if (!FIPv4Address::Parse(Address, Ip) || Port < 0 || Port > 65535)
	{
		UE_LOG(LogMJTestbed, Error, TEXT("Receiver: '%s:%d' is not an IPv4 address and port"), *Address, Port);
		return false;
	}
	const UMJTestbedSettings* Settings = GetDefault<UMJTestbedSettings>();
	// Not AsReusable(): a second process bound to the same UDP port would silently take datagrams.
	Socket = FUdpSocketBuilder(TEXT("MJTestbedManifestReceiver"))
				 .AsNonBlocking()
				 .BoundToAddress(Ip)
				 .BoundToPort(static_cast<uint16>(Port))
				 .WithReceiveBufferSize(Settings->ReceiveBufferBytes)
				 .Build();
	if (Socket == nullptr)
	{
		UE_LOG(LogMJTestbed, Error, TEXT("Receiver: cannot bind UDP %s:%d"), *Address, Port);
		return false;
	}
	BoundPort = Socket->GetPortNo();
	Worker = MakeUnique<FMJTestbedReceiverWorker>(Socket, Settings->JsonParser, Settings->MaxQueuedManifests);
	Thread = FRunnableThread::Create(Worker.Get(), TEXT("MJTestbedReceiver"), 0, TPri_AboveNormal);
	if (Thread == nullptr)
	{
		UE_LOG(LogMJTestbed, Error, TEXT("Receiver: cannot start the receive thread"));
		StopListening();
		return false;
	}
	UE_LOG(LogMJTestbed, Log, TEXT("Receiver: listening for ScenarioManifest on UDP %s:%d"), *Address, BoundPort);
	return true;
}

void UMJTestbedReceiverSubsystem::StopListening()
{
	if (Thread != nullptr)
	{
		Thread->Kill(true);  // calls Worker->Stop() and waits for Run() to return
		delete Thread;
		Thread = nullptr;
	}
	Worker.Reset();
	if (Socket != nullptr)
	{
		Socket->Close();
		ISocketSubsystem::Get(PLATFORM_SOCKETSUBSYSTEM)->DestroySocket(Socket);
		Socket = nullptr;
	}
	BoundPort = 0;
}

FMJTestbedReceiverStats UMJTestbedReceiverSubsystem::GetStats() const
{
	FMJTestbedReceiverStats Stats;
	Stats.BoundPort = BoundPort;
	if (!Worker.IsValid())
	{
		return Stats;
	}
	Stats.Datagrams = Worker->Datagrams.load();
	Stats.Parts = Worker->Parts.load();
	Stats.Accepted = Worker->Accepted.load();
	for (int32 i = 1; i <= FMJTestbedReceiverWorker::QueueFullIndex; ++i)
	{
		const int64 N = Worker->Dropped[i].load();
		if (N > 0)
		{
			Stats.DroppedByReason.Add(ReasonName(i), N);
			Stats.Malformed += N;
		}
	}
	return Stats;
}

int32 UMJTestbedReceiverSubsystem::DrainManifests(TArray<FMJTestbedQueuedManifest>& Out)
{
	if (!Worker.IsValid())
	{
		return 0;
	}
	int32 N = 0;
	FMJTestbedQueuedManifest Item;
	while (Worker->Queue.Dequeue(Item))
	{
		Worker->Queued.fetch_sub(1);
		Out.Add(MoveTemp(Item));
		++N;
	}
	return N;
}
