"""Memory a cohort's members hold while it runs: peak resident memory of sampling and starting
N members per grade, per member. Sets popsim.virtual_cohort.request.MEMBER_BYTES.

    python benchmarks/member_memory.py [N] [--grade all] [--start paper]

With the paper's start no kernel runs; the fitted start (the default of a cohort) runs the
pilots and predicts every member's start from a quadratic design matrix of the parameters that
vary, the largest temporary per member.
"""

import argparse
import resource

from popsim.virtual_cohort.request import MEMBER_BYTES, CohortRequest
from popsim.virtual_cohort.starts import build_members


def peak_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kilobytes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", type=int, nargs="?", default=100_000)
    parser.add_argument("--grade", default="all")
    parser.add_argument("--start", default="paper")
    args = parser.parse_args()
    n = args.n
    request = CohortRequest(n=n, grade=args.grade, start=args.start)
    before = peak_bytes()
    members = build_members(request)
    used = peak_bytes() - before
    per_member = used / request.size
    print(f"python benchmarks/member_memory.py {n} --grade {args.grade} --start {args.start}: "
          f"{request.size:,} members, peak resident "
          f"memory +{used / 2**20:.0f} MiB, {per_member:.0f} bytes per member "
          f"(MEMBER_BYTES = {MEMBER_BYTES}: {MEMBER_BYTES / per_member:.1f}x that)")
    del members


if __name__ == "__main__":
    main()
