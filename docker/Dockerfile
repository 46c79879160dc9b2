# CPU image: API, pages and an in-process worker on SQLite (set DATABASE_URL for PostgreSQL).
#   docker build -f docker/Dockerfile -t gelsweep .
#   docker run -p 8000:8000 -v gelsweep-data:/data gelsweep
FROM python:3.12-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY engine engine
COPY api api
COPY db db
COPY examples examples
RUN pip install --no-cache-dir '.[service,postgres]'
ENV DATABASE_URL=sqlite:////data/gelsweep.db
VOLUME /data
EXPOSE 8000
HEALTHCHECK CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health')"
CMD ["gelsweep", "serve", "--host", "0.0.0.0", "--port", "8000"]
