"""The defaults of a run's options, each written once, here.

:func:`quadfmi.master.plan.make_plan` applies them when it builds a run's plan; the command line
shows them in its help texts. The coupling algorithm's default (Gauss-Seidel) is
:func:`quadfmi.master.algorithm.coupling_algorithm`'s, the stop time and step the SSD's.
"""

#: Threads stepping the components of one run: on the project's shared 2-core machine no thread
#: count was measured faster (docs/benchmarks.md), and a default that follows the machine's load
#: would make the speed of a run depend on the moment it starts.
THREADS = 1
#: ``quadfmi run``'s recording interval (s); the library's (``simulate``) is every step.
RUN_OUTPUT_INTERVAL = 0.01
#: The label of "no parameter set" (an archive that binds none): in ``summary.json``, in the
#: default results folders of ``quadfmi run`` and ``quadfmi sweep``.
NO_PARAMETER_SET = "none"
#: The engine of a run (``quadfmi run --engine``).
ENGINE = "master"
#: A show's transition (``quadfmi formation --to``): its start and duration (s); the show flies
#: 20 s, or twice the duration after the start if longer.
TRANSITION_START = 2.0
TRANSITION_DURATION = 10.0
