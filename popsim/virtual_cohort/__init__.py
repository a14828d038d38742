"""The virtual cohort (a package named apart from the API's popsim.cohort function): its
request (request.py), its members sampled from the definition (sampling.py) and started near
their limit cycles (starts.py), chunks run on the CPU (batches.py) and in order, pipelined on a
GPU (pipeline.py), the rows built from the kernels' output (rows.py), the local run that
writes the file through popsim.io.chunks (run.py), and one member of a file simulated again
(saved_member.py). Where a run goes (here or a Dask cluster): popsim.api.schedule."""
