// Conversions between the engine-free core's types and Unreal's.
#pragma once

#include "CoreMinimal.h"
#include "Dom/JsonObject.h"
#include "Dom/JsonValue.h"
#include "MJTestbedTypes.h"
#include "mjt/icd.hpp"
#include "mjt/json.hpp"
#include "mjt/pose_math.hpp"

#include <string>

namespace MJTestbed
{
inline FVector ToFVector(const mjt::Vec3& V) { return FVector(V.x, V.y, V.z); }
inline mjt::Vec3 ToCore(const FVector& V) { return mjt::Vec3{V.X, V.Y, V.Z}; }

/** Core quaternions are (w, x, y, z); FQuat's constructor takes (X, Y, Z, W). */
inline FQuat ToFQuat(const mjt::Quat& Q) { return FQuat(Q.x, Q.y, Q.z, Q.w); }
inline mjt::Quat ToCore(const FQuat& Q) { return mjt::Quat{Q.W, Q.X, Q.Y, Q.Z}; }

inline std::string ToUtf8(const FString& S)
{
	FTCHARToUTF8 Conv(*S);
	return std::string(reinterpret_cast<const char*>(Conv.Get()), static_cast<size_t>(Conv.Length()));
}

inline FString FromUtf8(const std::string& S)
{
	FUTF8ToTCHAR Conv(reinterpret_cast<const ANSICHAR*>(S.data()), static_cast<int32>(S.size()));
	return FString(Conv.Length(), Conv.Get());
}

inline EMJTestbedEntityKind ToUnreal(mjt::icd::EntityKind K) { return static_cast<EMJTestbedEntityKind>(static_cast<uint8>(K)); }
inline EMJTestbedStatus ToUnreal(mjt::icd::OperationalStatus S) { return static_cast<EMJTestbedStatus>(static_cast<uint8>(S)); }
inline EMJTestbedThreatLevel ToUnreal(mjt::icd::ThreatLevel T) { return static_cast<EMJTestbedThreatLevel>(static_cast<uint8>(T)); }

/**
 * Unreal's JSON DOM -> the core's, so that FJsonSerializer output goes through the same ICD
 * validation as the core parser's. FJsonValueNumber keeps only a double, so integral values
 * within +-2^53 become integer literals (a manifest's "tick": 7.0 is then accepted, where the
 * strict parser and Python refuse it; select CoreStrict for exact parity).
 */
inline mjt::json::Value ToCoreJson(const TSharedPtr<FJsonValue>& V)
{
	using mjt::json::Value;
	if (!V.IsValid())
	{
		return Value::null();
	}
	switch (V->Type)
	{
	case EJson::String:
		return Value::string(ToUtf8(V->AsString()));
	case EJson::Number:
	{
		const double D = V->AsNumber();
		if (FMath::IsFinite(D) && D == FMath::FloorToDouble(D) && FMath::Abs(D) <= 9007199254740992.0)
		{
			return Value::integer(static_cast<int64>(D));
		}
		return Value::number(D);
	}
	case EJson::Boolean:
		return Value::boolean(V->AsBool());
	case EJson::Array:
	{
		Value Out = Value::array();
		for (const TSharedPtr<FJsonValue>& Item : V->AsArray())
		{
			Out.push_back(ToCoreJson(Item));
		}
		return Out;
	}
	case EJson::Object:
	{
		Value Out = Value::object();
		const TSharedPtr<FJsonObject>& Obj = V->AsObject();
		if (Obj.IsValid())
		{
			for (const TPair<FString, TSharedPtr<FJsonValue>>& Pair : Obj->Values)
			{
				Out.set(ToUtf8(Pair.Key), ToCoreJson(Pair.Value));
			}
		}
		return Out;
	}
	case EJson::None:
	case EJson::Null:
	default:
		return Value::null();
	}
}
}  // namespace MJTestbed
