"""``nrotor-lab``: the browser dashboard (being built; see the project's issues)."""

import sys


def main(argv=None) -> int:
    print("nrotor-lab: the dashboard is not built yet; meanwhile try `nrotor trim presets/crazyflie2.yaml`.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
