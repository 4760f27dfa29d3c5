# openapi-python-client's settings for a client generated from openapi.json (the CI's
# tests/python/generated_client.py uses every operation of one). The generator reads one
# media type per response and knows JSON, text and octet-stream: Parquet and SVG are bytes.
content_type_overrides:
  application/vnd.apache.parquet: application/octet-stream
  image/svg+xml: application/octet-stream
post_hooks: []
