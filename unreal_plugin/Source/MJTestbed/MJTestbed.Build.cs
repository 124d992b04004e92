// MJTestbed runtime module. The engine-free core (unreal_plugin/core, C++17, no third-party
// code) is compiled into this module: Private/MJTestbedCore.cpp #includes its sources, and its
// headers come from core/include. The same sources are built and unit-tested outside Unreal with
// CMake (`make cpp`), so the validation and interpolation code here is the tested code.
using System.IO;
using UnrealBuildTool;

public class MJTestbed : ModuleRules
{
	public MJTestbed(ReadOnlyTargetRules Target) : base(Target)
	{
		PCHUsage = PCHUsageMode.UseExplicitOrSharedPCHs;

		string CoreDir = Path.GetFullPath(Path.Combine(ModuleDirectory, "..", "..", "core"));
		PublicIncludePaths.Add(Path.Combine(CoreDir, "include"));

		PublicDependencyModuleNames.AddRange(new string[]
		{
			"Core",
			"CoreUObject",
			"Engine",
			"DeveloperSettings",
		});

		PrivateDependencyModuleNames.AddRange(new string[]
		{
			"Sockets",
			"Networking",
			"Json",
		});

		// The core uses no exceptions and no RTTI, like the rest of the engine (both stay off).
		bEnableExceptions = false;
		bUseRTTI = false;
	}
}
