"""backend: the web service around fusion (REST API, database, file store, jobs).

Dependency direction: backend imports fusion; fusion never imports backend. Only the job tasks
(backend.jobs.tasks) and the upload validation (backend.ingest) call into fusion.
"""
