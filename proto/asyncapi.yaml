asyncapi: 3.0.0
info:
  title: volserve
  version: "1.0"
  description: |
    Remote volume rendering over one websocket. Text messages are JSON-RPC 2.0
    (proto/schemas/envelope.json); binary messages are a 4-byte big-endian header
    length, a JSON header (proto/schemas/binary.json) and a payload. proto/README.md
    is the prose contract; the JSON Schemas (2020-12) are referenced below by file.
    Every request is answered on the same channel by a result with the same id or
    an error (envelope.json#/$defs/failure, with data.path pointing at the field).
    Messages larger than limits.max_message_bytes close the connection with code 1009.
defaultContentType: application/json
servers:
  local:
    host: "localhost:8765"
    protocol: ws
    pathname: /ws
    description: "`volserve serve`; with --token, send ?token=T or Authorization: Bearer T (else HTTP 401)."
    security:
      - $ref: '#/components/securitySchemes/bearer'
channels:
  ws:
    address: /ws
    description: The one channel; requests, results, errors, notifications and binary frames share it.
    messages:
      serverHelloRequest:
        $ref: '#/components/messages/serverHelloRequest'
      serverHelloResult:
        $ref: '#/components/messages/serverHelloResult'
      volumeListRequest:
        $ref: '#/components/messages/volumeListRequest'
      volumeListResult:
        $ref: '#/components/messages/volumeListResult'
      volumeOpenRequest:
        $ref: '#/components/messages/volumeOpenRequest'
      volumeOpenResult:
        $ref: '#/components/messages/volumeOpenResult'
      volumeUploadRequest:
        $ref: '#/components/messages/volumeUploadRequest'
      volumeUploadResult:
        $ref: '#/components/messages/volumeUploadResult'
      volumeCommitRequest:
        $ref: '#/components/messages/volumeCommitRequest'
      volumeCommitResult:
        $ref: '#/components/messages/volumeCommitResult'
      volumeCancelRequest:
        $ref: '#/components/messages/volumeCancelRequest'
      volumeCancelResult:
        $ref: '#/components/messages/volumeCancelResult'
      volumeInfoRequest:
        $ref: '#/components/messages/volumeInfoRequest'
      volumeInfoResult:
        $ref: '#/components/messages/volumeInfoResult'
      volumeProbeRequest:
        $ref: '#/components/messages/volumeProbeRequest'
      volumeProbeResult:
        $ref: '#/components/messages/volumeProbeResult'
      volumeCloseRequest:
        $ref: '#/components/messages/volumeCloseRequest'
      volumeCloseResult:
        $ref: '#/components/messages/volumeCloseResult'
      tfPresetsRequest:
        $ref: '#/components/messages/tfPresetsRequest'
      tfPresetsResult:
        $ref: '#/components/messages/tfPresetsResult'
      tfImportRequest:
        $ref: '#/components/messages/tfImportRequest'
      tfImportResult:
        $ref: '#/components/messages/tfImportResult'
      tfExportRequest:
        $ref: '#/components/messages/tfExportRequest'
      tfExportResult:
        $ref: '#/components/messages/tfExportResult'
      tfThumbnailRequest:
        $ref: '#/components/messages/tfThumbnailRequest'
      tfThumbnailResult:
        $ref: '#/components/messages/tfThumbnailResult'
      tfSampleRequest:
        $ref: '#/components/messages/tfSampleRequest'
      tfSampleResult:
        $ref: '#/components/messages/tfSampleResult'
      sceneCreateRequest:
        $ref: '#/components/messages/sceneCreateRequest'
      sceneCreateResult:
        $ref: '#/components/messages/sceneCreateResult'
      sceneUpdateRequest:
        $ref: '#/components/messages/sceneUpdateRequest'
      sceneUpdateResult:
        $ref: '#/components/messages/sceneUpdateResult'
      sceneGetRequest:
        $ref: '#/components/messages/sceneGetRequest'
      sceneGetResult:
        $ref: '#/components/messages/sceneGetResult'
      sceneDeleteRequest:
        $ref: '#/components/messages/sceneDeleteRequest'
      sceneDeleteResult:
        $ref: '#/components/messages/sceneDeleteResult'
      sceneRenderRequest:
        $ref: '#/components/messages/sceneRenderRequest'
      sceneRenderResult:
        $ref: '#/components/messages/sceneRenderResult'
      framesSubscribeRequest:
        $ref: '#/components/messages/framesSubscribeRequest'
      framesSubscribeResult:
        $ref: '#/components/messages/framesSubscribeResult'
      framesAckRequest:
        $ref: '#/components/messages/framesAckRequest'
      framesAckResult:
        $ref: '#/components/messages/framesAckResult'
      framesUnsubscribeRequest:
        $ref: '#/components/messages/framesUnsubscribeRequest'
      framesUnsubscribeResult:
        $ref: '#/components/messages/framesUnsubscribeResult'
      jobsSubmitRequest:
        $ref: '#/components/messages/jobsSubmitRequest'
      jobsSubmitResult:
        $ref: '#/components/messages/jobsSubmitResult'
      jobsGetRequest:
        $ref: '#/components/messages/jobsGetRequest'
      jobsGetResult:
        $ref: '#/components/messages/jobsGetResult'
      jobsListRequest:
        $ref: '#/components/messages/jobsListRequest'
      jobsListResult:
        $ref: '#/components/messages/jobsListResult'
      jobsCancelRequest:
        $ref: '#/components/messages/jobsCancelRequest'
      jobsCancelResult:
        $ref: '#/components/messages/jobsCancelResult'
      jobsDeleteRequest:
        $ref: '#/components/messages/jobsDeleteRequest'
      jobsDeleteResult:
        $ref: '#/components/messages/jobsDeleteResult'
      jobsResultsRequest:
        $ref: '#/components/messages/jobsResultsRequest'
      jobsResultsResult:
        $ref: '#/components/messages/jobsResultsResult'
      jobsThumbnailRequest:
        $ref: '#/components/messages/jobsThumbnailRequest'
      jobsThumbnailResult:
        $ref: '#/components/messages/jobsThumbnailResult'
      jobsSubscribeRequest:
        $ref: '#/components/messages/jobsSubscribeRequest'
      jobsSubscribeResult:
        $ref: '#/components/messages/jobsSubscribeResult'
      jobsUnsubscribeRequest:
        $ref: '#/components/messages/jobsUnsubscribeRequest'
      jobsUnsubscribeResult:
        $ref: '#/components/messages/jobsUnsubscribeResult'
      jobProgress:
        $ref: '#/components/messages/jobProgress'
      jobFinished:
        $ref: '#/components/messages/jobFinished'
      thumbnail:
        $ref: '#/components/messages/thumbnail'
      error:
        $ref: '#/components/messages/error'
      framesError:
        $ref: '#/components/messages/framesError'
      serverShutdown:
        $ref: '#/components/messages/serverShutdown'
      frame:
        $ref: '#/components/messages/frame'
      uploadChunk:
        $ref: '#/components/messages/uploadChunk'
operations:
  serverHello:
    action: receive
    title: server.hello
    summary: "First call: protocol version and capabilities (renderers, formats, presets, limits, GL strings)."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/serverHelloRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/serverHelloResult'
        - $ref: '#/channels/ws/messages/error'
  volumeList:
    action: receive
    title: volume.list
    summary: "Datasets in the data directory and the synthetic kinds."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/volumeListRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/volumeListResult'
        - $ref: '#/channels/ws/messages/error'
  volumeOpen:
    action: receive
    title: volume.open
    summary: "Open a file of the data directory or a synthetic dataset."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/volumeOpenRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/volumeOpenResult'
        - $ref: '#/channels/ws/messages/error'
  volumeUpload:
    action: receive
    title: volume.upload
    summary: "Begin an upload; the bytes follow as binary upload chunks."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/volumeUploadRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/volumeUploadResult'
        - $ref: '#/channels/ws/messages/error'
  volumeCommit:
    action: receive
    title: volume.commit
    summary: "Finish an upload once every chunk arrived."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/volumeCommitRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/volumeCommitResult'
        - $ref: '#/channels/ws/messages/error'
  volumeCancel:
    action: receive
    title: volume.cancel
    summary: "Stop an upload in progress or a pending volume.open/volume.commit (that call answers -32008)."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/volumeCancelRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/volumeCancelResult'
        - $ref: '#/channels/ws/messages/error'
  volumeInfo:
    action: receive
    title: volume.info
    summary: "Dims, dtype, spacing, value range and histogram of an opened volume."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/volumeInfoRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/volumeInfoResult'
        - $ref: '#/channels/ws/messages/error'
  volumeProbe:
    action: receive
    title: volume.probe
    summary: "Values (data units), voxel indices and patient positions under world points."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/volumeProbeRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/volumeProbeResult'
        - $ref: '#/channels/ws/messages/error'
  volumeClose:
    action: receive
    title: volume.close
    summary: "Close a volume (and the scenes on it)."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/volumeCloseRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/volumeCloseResult'
        - $ref: '#/channels/ws/messages/error'
  tfPresets:
    action: receive
    title: tf.presets
    summary: "Named TF presets with the render settings they suit."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/tfPresetsRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/tfPresetsResult'
        - $ref: '#/channels/ws/messages/error'
  tfImport:
    action: receive
    title: tf.import
    summary: "Read a TF file (volserve, ParaView preset JSON, Slicer .vp) into TF JSON and render options."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/tfImportRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/tfImportResult'
        - $ref: '#/channels/ws/messages/error'
  tfExport:
    action: receive
    title: tf.export
    summary: "Write a TF as a volserve, ParaView or Slicer file."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/tfExportRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/tfExportResult'
        - $ref: '#/channels/ws/messages/error'
  tfThumbnail:
    action: receive
    title: tf.thumbnail
    summary: "One preset rendered small on an open volume, base64 in the result; cached per volume and preset."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/tfThumbnailRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/tfThumbnailResult'
        - $ref: '#/channels/ws/messages/error'
  tfSample:
    action: receive
    title: tf.sample
    summary: "A TF evaluated at n data values (colour, opacity per reference step): draw TF curves without client-side copies."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/tfSampleRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/tfSampleResult'
        - $ref: '#/channels/ws/messages/error'
  sceneCreate:
    action: receive
    title: scene.create
    summary: "Create a scene on an opened volume."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/sceneCreateRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/sceneCreateResult'
        - $ref: '#/channels/ws/messages/error'
  sceneUpdate:
    action: receive
    title: scene.update
    summary: "Partial update; subscribed frames follow."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/sceneUpdateRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/sceneUpdateResult'
        - $ref: '#/channels/ws/messages/error'
  sceneGet:
    action: receive
    title: scene.get
    summary: "The scene as the server holds it."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/sceneGetRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/sceneGetResult'
        - $ref: '#/channels/ws/messages/error'
  sceneDelete:
    action: receive
    title: scene.delete
    summary: "Delete a scene and its frame streams."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/sceneDeleteRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/sceneDeleteResult'
        - $ref: '#/channels/ws/messages/error'
  sceneRender:
    action: receive
    title: scene.render
    summary: "One still; a binary frame (header.request = this id) precedes the result."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/sceneRenderRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/sceneRenderResult'
        - $ref: '#/channels/ws/messages/error'
  framesSubscribe:
    action: receive
    title: frames.subscribe
    summary: "Start a flow-controlled frame stream of a scene."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/framesSubscribeRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/framesSubscribeResult'
        - $ref: '#/channels/ws/messages/error'
  framesAck:
    action: receive
    title: frames.ack
    summary: "Acknowledge frames up to seq (may be sent as a notification)."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/framesAckRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/framesAckResult'
        - $ref: '#/channels/ws/messages/error'
  framesUnsubscribe:
    action: receive
    title: frames.unsubscribe
    summary: "Stop a frame stream."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/framesUnsubscribeRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/framesUnsubscribeResult'
        - $ref: '#/channels/ws/messages/error'
  jobsSubmit:
    action: receive
    title: jobs.submit
    summary: "Queue a TF-search job on a data-directory path or a synthetic volume (durable, server-wide id)."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsSubmitRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsSubmitResult'
        - $ref: '#/channels/ws/messages/error'
  jobsGet:
    action: receive
    title: jobs.get
    summary: "A job: params, state, progress, times, error."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsGetRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsGetResult'
        - $ref: '#/channels/ws/messages/error'
  jobsList:
    action: receive
    title: jobs.list
    summary: "Every job (optionally in one state), oldest first."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsListRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsListResult'
        - $ref: '#/channels/ws/messages/error'
  jobsCancel:
    action: receive
    title: jobs.cancel
    summary: "Cancel a queued or running job (within 1 s; partial results stay)."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsCancelRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsCancelResult'
        - $ref: '#/channels/ws/messages/error'
  jobsDelete:
    action: receive
    title: jobs.delete
    summary: "Delete a job that is not running, with its results."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsDeleteRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsDeleteResult'
        - $ref: '#/channels/ws/messages/error'
  jobsResults:
    action: receive
    title: jobs.results
    summary: "Ranked results (partial while the job runs)."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsResultsRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsResultsResult'
        - $ref: '#/channels/ws/messages/error'
  jobsThumbnail:
    action: receive
    title: jobs.thumbnail
    summary: "A result's thumbnail: a binary PNG message (header type thumbnail) precedes the result."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsThumbnailRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsThumbnailResult'
        - $ref: '#/channels/ws/messages/error'
  jobsSubscribe:
    action: receive
    title: jobs.subscribe
    summary: "Watch a job: job.progress and job.finished notifications follow."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsSubscribeRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsSubscribeResult'
        - $ref: '#/channels/ws/messages/error'
  jobsUnsubscribe:
    action: receive
    title: jobs.unsubscribe
    summary: "Stop watching a job."
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobsUnsubscribeRequest'
    reply:
      channel:
        $ref: '#/channels/ws'
      messages:
        - $ref: '#/channels/ws/messages/jobsUnsubscribeResult'
        - $ref: '#/channels/ws/messages/error'
  uploadChunk:
    action: receive
    title: upload chunk
    summary: Binary chunk of a volume.upload at a multiple of chunk_bytes; bad chunks are answered with an error whose id is null.
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/uploadChunk'
  frame:
    action: send
    title: frame
    summary: Binary image of a scene.render call or a subscription (at most limits.frames_in_flight unacknowledged per subscription).
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/frame'
  framesError:
    action: send
    title: frames.error
    summary: Notification that a subscribed frame could not be rendered.
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/framesError'
  serverShutdown:
    action: send
    title: server.shutdown
    summary: Notification to every connection that the server is stopping (the socket closes right after).
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/serverShutdown'
  jobProgress:
    action: send
    title: job.progress
    summary: Notification to a job's watchers, at least every 2 s while it runs.
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobProgress'
  jobFinished:
    action: send
    title: job.finished
    summary: Notification to a job's watchers that it ended (finished, failed or cancelled).
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/jobFinished'
  thumbnail:
    action: send
    title: thumbnail
    summary: Binary PNG of a jobs.thumbnail call (header.request = its id), sent before its result.
    channel:
      $ref: '#/channels/ws'
    messages:
      - $ref: '#/channels/ws/messages/thumbnail'
components:
  securitySchemes:
    bearer:
      type: httpApiKey
      name: Authorization
      in: header
      description: "Bearer token, or the token query parameter on the /ws URL. Only when the server runs with --token."
  messages:
    serverHelloRequest:
      name: server.hello
      title: server.hello request
      summary: "First call: protocol version and capabilities (renderers, formats, presets, limits, GL strings)."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: server.hello
                params:
                  $ref: './schemas/server.json#/$defs/hello_params'
    serverHelloResult:
      name: server.hello result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/server.json#/$defs/hello_result'
    volumeListRequest:
      name: volume.list
      title: volume.list request
      summary: "Datasets in the data directory and the synthetic kinds."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: volume.list
                params:
                  $ref: './schemas/volume.json#/$defs/list_params'
    volumeListResult:
      name: volume.list result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/volume.json#/$defs/list_result'
    volumeOpenRequest:
      name: volume.open
      title: volume.open request
      summary: "Open a file of the data directory or a synthetic dataset."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: volume.open
                params:
                  $ref: './schemas/volume.json#/$defs/open_params'
    volumeOpenResult:
      name: volume.open result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/volume.json#/$defs/opened'
    volumeUploadRequest:
      name: volume.upload
      title: volume.upload request
      summary: "Begin an upload; the bytes follow as binary upload chunks."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: volume.upload
                params:
                  $ref: './schemas/volume.json#/$defs/upload_params'
    volumeUploadResult:
      name: volume.upload result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/volume.json#/$defs/upload_result'
    volumeCommitRequest:
      name: volume.commit
      title: volume.commit request
      summary: "Finish an upload once every chunk arrived."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: volume.commit
                params:
                  $ref: './schemas/volume.json#/$defs/commit_params'
    volumeCommitResult:
      name: volume.commit result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/volume.json#/$defs/opened'
    volumeCancelRequest:
      name: volume.cancel
      title: volume.cancel request
      summary: "Stop an upload in progress or a pending volume.open/volume.commit."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: volume.cancel
                params:
                  $ref: './schemas/volume.json#/$defs/cancel_params'
    volumeCancelResult:
      name: volume.cancel result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/volume.json#/$defs/cancel_result'
    volumeInfoRequest:
      name: volume.info
      title: volume.info request
      summary: "Dims, dtype, spacing, value range and histogram of an opened volume."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: volume.info
                params:
                  $ref: './schemas/volume.json#/$defs/id_params'
    volumeInfoResult:
      name: volume.info result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/volume.json#/$defs/info'
    volumeProbeRequest:
      name: volume.probe
      title: volume.probe request
      summary: "Values (data units), voxel indices and patient positions under world points."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: volume.probe
                params:
                  $ref: './schemas/volume.json#/$defs/probe_params'
    volumeProbeResult:
      name: volume.probe result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/volume.json#/$defs/probe_result'
    volumeCloseRequest:
      name: volume.close
      title: volume.close request
      summary: "Close a volume (and the scenes on it)."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: volume.close
                params:
                  $ref: './schemas/volume.json#/$defs/id_params'
    volumeCloseResult:
      name: volume.close result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/volume.json#/$defs/close_result'
    tfPresetsRequest:
      name: tf.presets
      title: tf.presets request
      summary: "Named TF presets with the render settings they suit."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: tf.presets
                params:
                  $ref: './schemas/scene.json#/$defs/presets_params'
    tfPresetsResult:
      name: tf.presets result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/presets_result'
    tfImportRequest:
      name: tf.import
      title: tf.import request
      summary: "Read a TF file (volserve, ParaView preset JSON, Slicer .vp) into TF JSON and render options."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: tf.import
                params:
                  $ref: './schemas/scene.json#/$defs/import_params'
    tfImportResult:
      name: tf.import result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/import_result'
    tfExportRequest:
      name: tf.export
      title: tf.export request
      summary: "Write a TF as a volserve, ParaView or Slicer file."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: tf.export
                params:
                  $ref: './schemas/scene.json#/$defs/export_params'
    tfExportResult:
      name: tf.export result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/export_result'
    tfThumbnailRequest:
      name: tf.thumbnail
      title: tf.thumbnail request
      summary: "One preset rendered small on an open volume."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: tf.thumbnail
                params:
                  $ref: './schemas/scene.json#/$defs/thumbnail_params'
    tfThumbnailResult:
      name: tf.thumbnail result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/thumbnail_result'
    tfSampleRequest:
      name: tf.sample
      title: tf.sample request
      summary: "A TF evaluated at n data values (colour, opacity per reference step): draw TF curves without client-side copies."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: tf.sample
                params:
                  $ref: './schemas/scene.json#/$defs/sample_params'
    tfSampleResult:
      name: tf.sample result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/sample_result'
    sceneCreateRequest:
      name: scene.create
      title: scene.create request
      summary: "Create a scene on an opened volume."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: scene.create
                params:
                  $ref: './schemas/scene.json#/$defs/create_params'
    sceneCreateResult:
      name: scene.create result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/scene_result'
    sceneUpdateRequest:
      name: scene.update
      title: scene.update request
      summary: "Partial update; subscribed frames follow."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: scene.update
                params:
                  $ref: './schemas/scene.json#/$defs/update_params'
    sceneUpdateResult:
      name: scene.update result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/update_result'
    sceneGetRequest:
      name: scene.get
      title: scene.get request
      summary: "The scene as the server holds it."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: scene.get
                params:
                  $ref: './schemas/scene.json#/$defs/id_params'
    sceneGetResult:
      name: scene.get result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/scene_result'
    sceneDeleteRequest:
      name: scene.delete
      title: scene.delete request
      summary: "Delete a scene and its frame streams."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: scene.delete
                params:
                  $ref: './schemas/scene.json#/$defs/id_params'
    sceneDeleteResult:
      name: scene.delete result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/scene.json#/$defs/delete_result'
    sceneRenderRequest:
      name: scene.render
      title: scene.render request
      summary: "One still; a binary frame (header.request = this id) precedes the result."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: scene.render
                params:
                  $ref: './schemas/render.json#/$defs/params'
    sceneRenderResult:
      name: scene.render result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/render.json#/$defs/result'
    framesSubscribeRequest:
      name: frames.subscribe
      title: frames.subscribe request
      summary: "Start a flow-controlled frame stream of a scene."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: frames.subscribe
                params:
                  $ref: './schemas/frames.json#/$defs/subscribe_params'
    framesSubscribeResult:
      name: frames.subscribe result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/frames.json#/$defs/subscribe_result'
    framesAckRequest:
      name: frames.ack
      title: frames.ack request
      summary: "Acknowledge frames up to seq (may be sent as a notification)."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: frames.ack
                params:
                  $ref: './schemas/frames.json#/$defs/ack_params'
    framesAckResult:
      name: frames.ack result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/frames.json#/$defs/empty_result'
    framesUnsubscribeRequest:
      name: frames.unsubscribe
      title: frames.unsubscribe request
      summary: "Stop a frame stream."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: frames.unsubscribe
                params:
                  $ref: './schemas/frames.json#/$defs/unsubscribe_params'
    framesUnsubscribeResult:
      name: frames.unsubscribe result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/frames.json#/$defs/empty_result'
    jobsSubmitRequest:
      name: jobs.submit
      title: jobs.submit request
      summary: "Queue a TF-search job on a data-directory path or a synthetic volume (durable, server-wide id)."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.submit
                params:
                  $ref: './schemas/jobs.json#/$defs/submit_params'
    jobsSubmitResult:
      name: jobs.submit result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/submit_result'
    jobsGetRequest:
      name: jobs.get
      title: jobs.get request
      summary: "A job: params, state, progress, times, error."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.get
                params:
                  $ref: './schemas/jobs.json#/$defs/id_params'
    jobsGetResult:
      name: jobs.get result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/job'
    jobsListRequest:
      name: jobs.list
      title: jobs.list request
      summary: "Every job (optionally in one state), oldest first."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.list
                params:
                  $ref: './schemas/jobs.json#/$defs/list_params'
    jobsListResult:
      name: jobs.list result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/list_result'
    jobsCancelRequest:
      name: jobs.cancel
      title: jobs.cancel request
      summary: "Cancel a queued or running job (within 1 s; partial results stay)."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.cancel
                params:
                  $ref: './schemas/jobs.json#/$defs/id_params'
    jobsCancelResult:
      name: jobs.cancel result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/job'
    jobsDeleteRequest:
      name: jobs.delete
      title: jobs.delete request
      summary: "Delete a job that is not running, with its results."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.delete
                params:
                  $ref: './schemas/jobs.json#/$defs/id_params'
    jobsDeleteResult:
      name: jobs.delete result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/delete_result'
    jobsResultsRequest:
      name: jobs.results
      title: jobs.results request
      summary: "Ranked results (partial while the job runs)."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.results
                params:
                  $ref: './schemas/jobs.json#/$defs/id_params'
    jobsResultsResult:
      name: jobs.results result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/results_result'
    jobsThumbnailRequest:
      name: jobs.thumbnail
      title: jobs.thumbnail request
      summary: "A result's thumbnail: a binary PNG message (header type thumbnail) precedes the result."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.thumbnail
                params:
                  $ref: './schemas/jobs.json#/$defs/thumbnail_params'
    jobsThumbnailResult:
      name: jobs.thumbnail result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/thumbnail_result'
    jobsSubscribeRequest:
      name: jobs.subscribe
      title: jobs.subscribe request
      summary: "Watch a job: job.progress and job.finished notifications follow."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.subscribe
                params:
                  $ref: './schemas/jobs.json#/$defs/id_params'
    jobsSubscribeResult:
      name: jobs.subscribe result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/subscribe_result'
    jobsUnsubscribeRequest:
      name: jobs.unsubscribe
      title: jobs.unsubscribe request
      summary: "Stop watching a job."
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/request'
            - type: object
              required: [id, method]
              properties:
                method:
                  const: jobs.unsubscribe
                params:
                  $ref: './schemas/jobs.json#/$defs/id_params'
    jobsUnsubscribeResult:
      name: jobs.unsubscribe result
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/success'
            - type: object
              properties:
                result:
                  $ref: './schemas/jobs.json#/$defs/unsubscribe_result'
    jobProgress:
      name: job.progress
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/notification'
            - type: object
              properties:
                method:
                  const: job.progress
                params:
                  $ref: './schemas/jobs.json#/$defs/progress_params'
    jobFinished:
      name: job.finished
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/notification'
            - type: object
              properties:
                method:
                  const: job.finished
                params:
                  $ref: './schemas/jobs.json#/$defs/finished_params'
    thumbnail:
      name: thumbnail
      contentType: application/octet-stream
      summary: 4-byte big-endian N, N bytes of JSON header, then the PNG.
      headers:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          $ref: './schemas/jobs.json#/$defs/thumbnail_header'
    error:
      name: error
      summary: Error response; data.path is the RFC 6901 pointer of the offending field.
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          $ref: './schemas/envelope.json#/$defs/failure'
    framesError:
      name: frames.error
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/notification'
            - type: object
              properties:
                method:
                  const: frames.error
                params:
                  $ref: './schemas/frames.json#/$defs/error_notification_params'
    serverShutdown:
      name: server.shutdown
      payload:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          allOf:
            - $ref: './schemas/envelope.json#/$defs/notification'
            - type: object
              properties:
                method:
                  const: server.shutdown
                params:
                  $ref: './schemas/server.json#/$defs/shutdown_params'
    frame:
      name: frame
      contentType: application/octet-stream
      summary: 4-byte big-endian N, N bytes of JSON header, then the image (jpeg/png/exr, or raw little-endian float32 premultiplied linear RGBA, rows top to bottom).
      headers:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          $ref: './schemas/binary.json#/$defs/frame'
    uploadChunk:
      name: upload chunk
      contentType: application/octet-stream
      summary: 4-byte big-endian N, N bytes of JSON header, then the chunk's bytes.
      headers:
        schemaFormat: application/schema+json;version=2020-12
        schema:
          $ref: './schemas/binary.json#/$defs/upload'
