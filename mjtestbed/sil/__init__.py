"""Software in the loop: the one kernel paced in real time, with its physics, SUT commands and
events over sockets (:mod:`mjtestbed.sil.session`)."""
