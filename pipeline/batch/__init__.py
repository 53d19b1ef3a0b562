"""Batch jobs: nightly fleet wheel-wear runs and track-section surveys on dask."""

import pyarrow as pa

# The system allocator for Arrow buffers in every process that imports the batch jobs
# (driver, workers, reports): Arrow's default mimalloc keeps freed pages per thread, which
# raised a worker's peak resident memory by about 35 MB; the system allocator returns them,
# and was no slower here (bench_fleet, 2,000 wheelsets).
pa.set_memory_pool(pa.system_memory_pool())
