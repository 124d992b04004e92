"""The runtime: child processes that die with their parent (:mod:`.procs`,
:mod:`.forkserver_guard`), resource faults as one line and an exit status (:mod:`.resources`),
garbage collection in the slack of a paced loop (:mod:`.slack_gc`), and TOML in and out
(:mod:`.tomlio`)."""
