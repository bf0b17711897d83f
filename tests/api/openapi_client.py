"""Imports a CVAT export through a client that openapi-python-client generated from gazelab's
/api/openapi.json, as a lab's script would: the generated function, its `version` and
`mapping` query arguments, the file as the body. Prints the status and the parsed answer as
JSON for the Rust test that runs it.

    python openapi_client.py BASE_URL TOKEN VIDEO_ID XML_PATH MAPPING_JSON
"""

import io
import json
import sys

from gazelab_api_client import AuthenticatedClient
from gazelab_api_client.api.scenes import import_cvat
from gazelab_api_client.models.cvat_imported import CvatImported
from gazelab_api_client.types import File

base, token, video, path, mapping = sys.argv[1:6]
client = AuthenticatedClient(base_url=base, token=token)
with open(path, "rb") as xml:
    response = import_cvat.sync_detailed(
        video_id=int(video),
        client=client,
        body=File(payload=io.BytesIO(xml.read()), file_name="annotations.xml"),
        version=0,
        mapping=mapping,
    )
answer = response.parsed
print(
    json.dumps(
        {
            "status": int(response.status_code),
            "version": answer.version if isinstance(answer, CvatImported) else None,
            "imported_tracks": answer.report.imported_tracks
            if isinstance(answer, CvatImported)
            else None,
        }
    )
)
