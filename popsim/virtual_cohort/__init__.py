"""The virtual cohort (a package named apart from the API's popsim.cohort function): its
request and members (members.py: sampling, starts, chunks), the rows built
from the kernels' output and their chunk store (rows.py), the local run that writes the file
(run.py), and one member of a file simulated again (member.py)."""
