"""Memory a cohort's members hold while it runs: peak resident memory of sampling and starting
N members (paper start, so no kernel runs), per member. Sets
popsim.virtual_cohort.members.MEMBER_BYTES.

    python benchmarks/member_memory.py [N]
"""

import resource
import sys

from popsim.virtual_cohort.members import MEMBER_BYTES, CohortRequest, build_members


def peak_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kilobytes


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
    request = CohortRequest(n=n, grade="all", start="paper")
    before = peak_bytes()
    members = build_members(request)
    used = peak_bytes() - before
    per_member = used / request.size
    print(f"python benchmarks/member_memory.py {n}: {request.size:,} members, peak resident "
          f"memory +{used / 2**20:.0f} MiB, {per_member:.0f} bytes per member "
          f"(MEMBER_BYTES = {MEMBER_BYTES}: {MEMBER_BYTES / per_member:.1f}x that)")
    del members


if __name__ == "__main__":
    main()
