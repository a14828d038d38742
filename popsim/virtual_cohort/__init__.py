"""The virtual cohort (a package named apart from the API's popsim.cohort function): its
request and members (members.py: sampling, starts, chunks), the rows built
from the kernels' output (rows.py), the local run that writes the file through
popsim.io.chunks (run.py), and one member of a file simulated again (member.py)."""
