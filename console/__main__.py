"""``python -m console``. A SIGTERM from the first instant (systemd giving up on a slow
start, say) stops the console with one line: the handler is set before the imports,
which take seconds on a cold machine (``console.cli.main`` then keeps it)."""

import signal
import sys

_signals: list[str] = []


def _interrupt(signum: int, _frame: object) -> None:
    _signals.append(signal.Signals(signum).name)
    raise KeyboardInterrupt(signal.Signals(signum).name)


signal.signal(signal.SIGTERM, _interrupt)
try:
    from console.cli import main
except KeyboardInterrupt as exc:
    print(f"stopped ({exc}) while starting", file=sys.stderr)
    raise SystemExit(130) from None
if _signals:  # the interrupt was swallowed somewhere in the imports: stop all the same
    print(f"stopped ({_signals[0]}) while starting", file=sys.stderr)
    raise SystemExit(130)

raise SystemExit(main())
