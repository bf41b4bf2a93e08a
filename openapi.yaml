openapi: 3.1.0
info:
  title: millcal
  description: 'Calibration of DEM parameters: simulations, campaigns, calibrated sets.'
  version: 0.1.0
paths:
  /api/v1/health:
    get:
      tags:
      - service
      summary: Health
      operationId: health_api_v1_health_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                additionalProperties: true
                type: object
                title: Response Health Api V1 Health Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/metrics:
    get:
      tags:
      - service
      summary: Metrics
      operationId: metrics_api_v1_metrics_get
      parameters:
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Metrics Api V1 Metrics Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/jobs:
    post:
      tags:
      - jobs
      summary: Submit Job
      description: 'Queue a single simulation, ahead of campaigns and diagnoses. The config is

        checked now (bad input never reaches a worker), its planned steps too (422

        naming `time_step.dt` and the figures when over the step budget).'
      operationId: submit_job_api_v1_jobs_post
      parameters:
      - name: idempotency-key
        in: header
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 200
          - type: 'null'
          title: Idempotency-Key
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/SimulateRequest'
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Created'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
    get:
      tags:
      - jobs
      summary: List Jobs
      operationId: list_jobs_api_v1_jobs_get
      parameters:
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
          description: page size
          default: 50
          title: Limit
        description: page size
      - name: offset
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000000000
          minimum: 0
          description: items to skip
          default: 0
          title: Offset
        description: items to skip
      - name: state
        in: query
        required: false
        schema:
          anyOf:
          - enum:
            - queued
            - running
            - succeeded
            - failed
            - cancelled
            type: string
          - type: 'null'
          title: State
      - name: kind
        in: query
        required: false
        schema:
          anyOf:
          - enum:
            - simulate
            - campaign
            - diagnosis
            type: string
          - type: 'null'
          title: Kind
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Page'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/jobs/{job_id}:
    get:
      tags:
      - jobs
      summary: Get Job
      operationId: get_job_api_v1_jobs__job_id__get
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Job Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/jobs/{job_id}/events:
    get:
      tags:
      - jobs
      summary: Job Events
      operationId: job_events_api_v1_jobs__job_id__events_get
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Job Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: array
                items:
                  type: object
                  additionalProperties: true
                title: Response Job Events Api V1 Jobs  Job Id  Events Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/jobs/{job_id}/result:
    get:
      tags:
      - jobs
      summary: Job Result
      operationId: job_result_api_v1_jobs__job_id__result_get
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Job Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Job Result Api V1 Jobs  Job Id  Result Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/jobs/{job_id}/cancel:
    post:
      tags:
      - jobs
      summary: Cancel Job
      description: 'Cancel a queued job, or ask a running one to stop at its next

        heartbeat; again on a cancelled job, the same answer. 409 when the job

        already succeeded or failed.'
      operationId: cancel_job_api_v1_jobs__job_id__cancel_post
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Job Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/campaigns:
    post:
      tags:
      - campaigns
      summary: Create Campaign
      description: 'Queue a calibration campaign (its runs go after single simulations); 422

        naming the field when it is invalid or its runs plan more steps than the

        server''s step budget.'
      operationId: create_campaign_api_v1_campaigns_post
      parameters:
      - name: idempotency-key
        in: header
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 200
          - type: 'null'
          title: Idempotency-Key
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: true
              title: Body
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Created'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
    get:
      tags:
      - campaigns
      summary: List Campaigns
      operationId: list_campaigns_api_v1_campaigns_get
      parameters:
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
          description: page size
          default: 50
          title: Limit
        description: page size
      - name: offset
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000000000
          minimum: 0
          description: items to skip
          default: 0
          title: Offset
        description: items to skip
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Page'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/campaigns/{campaign_id}:
    get:
      tags:
      - campaigns
      summary: Get Campaign
      operationId: get_campaign_api_v1_campaigns__campaign_id__get
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Campaign Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Get Campaign Api V1 Campaigns  Campaign Id  Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/campaigns/{campaign_id}/cancel:
    post:
      tags:
      - campaigns
      summary: Cancel Campaign
      description: 'Cancel the campaign''s job and its queued runs; 409 when it already

        succeeded or failed.'
      operationId: cancel_campaign_api_v1_campaigns__campaign_id__cancel_post
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Campaign Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Cancel Campaign Api V1 Campaigns  Campaign Id  Cancel Post
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/campaigns/{campaign_id}/runs:
    get:
      tags:
      - campaigns
      summary: Campaign Runs
      description: 'The campaign''s DEM runs so far (its child jobs): state, run kind, free

        parameters and observed outputs of each; counts by state; `eta_s`, an upper

        estimate of the time the rest of the budget takes; `latest`, the last

        calibration step the campaign reported.'
      operationId: campaign_runs_api_v1_campaigns__campaign_id__runs_get
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Campaign Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Campaign Runs Api V1 Campaigns  Campaign Id  Runs Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/parameter-sets:
    get:
      tags:
      - parameter-sets
      summary: List Sets
      operationId: list_sets_api_v1_parameter_sets_get
      parameters:
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
          description: page size
          default: 50
          title: Limit
        description: page size
      - name: offset
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000000000
          minimum: 0
          description: items to skip
          default: 0
          title: Offset
        description: items to skip
      - name: name
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 200
          - type: 'null'
          title: Name
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Page'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/parameter-sets/{set_id}:
    get:
      tags:
      - parameter-sets
      summary: Get Set
      operationId: get_set_api_v1_parameter_sets__set_id__get
      parameters:
      - name: set_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Set Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Get Set Api V1 Parameter Sets  Set Id  Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/parameter-sets/{set_id}/export:
    get:
      tags:
      - parameter-sets
      summary: Export Set
      operationId: export_set_api_v1_parameter_sets__set_id__export_get
      parameters:
      - name: set_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Set Id
      - name: format
        in: query
        required: false
        schema:
          enum:
          - json
          - liggghts
          type: string
          default: json
          title: Format
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            text/plain:
              schema:
                type: string
        '401':
          description: missing or wrong bearer token
          content:
            text/plain:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            text/plain:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            text/plain:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            text/plain:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            text/plain:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/parameter-sets/{set_id}/surrogates:
    get:
      tags:
      - parameter-sets
      summary: Set Surrogates
      description: 'The campaign''s kriging surrogates refitted from the set''s stored runs: per

        observable, every run''s value with its leave-one-out prediction and standard

        deviation, Q², the LOO rms error and the fitted seed scatter. An observable

        proportional to a free parameter (a poured bulk density to the particle

        density) is modelled as their ratio: `modelled_as` says so, and Q², the rms

        error and the scatter are then the ratio''s, the points the observable''s.'
      operationId: set_surrogates_api_v1_parameter_sets__set_id__surrogates_get
      parameters:
      - name: set_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Set Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Set Surrogates Api V1 Parameter Sets  Set Id  Surrogates Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/parameter-sets/{set_id}/response-surface:
    get:
      tags:
      - parameter-sets
      summary: Set Response Surface
      description: 'An observable''s surrogate mean and standard deviation on an n × n grid over

        two free parameters (rows follow `y`, columns `x`), with the targets measured

        at the same conditions.'
      operationId: set_response_surface_api_v1_parameter_sets__set_id__response_surface_get
      parameters:
      - name: set_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Set Id
      - name: observable
        in: query
        required: true
        schema:
          type: string
          maxLength: 200
          description: e.g. `drum:aor`
          title: Observable
        description: e.g. `drum:aor`
      - name: x
        in: query
        required: true
        schema:
          type: string
          maxLength: 200
          description: free parameter on the x axis
          title: X
        description: free parameter on the x axis
      - name: y
        in: query
        required: true
        schema:
          type: string
          maxLength: 200
          description: free parameter on the y axis
          title: Y
        description: free parameter on the y axis
      - name: n
        in: query
        required: false
        schema:
          type: integer
          maximum: 60
          minimum: 5
          description: grid points per axis
          default: 25
          title: N
        description: grid points per axis
      - name: at
        in: query
        required: false
        schema:
          type: array
          items:
            type: string
          maxItems: 50
          description: 'NAME=VALUE: the other free parameters (default: the best set) and conditions (default:
            the observable''s first target)'
          default: []
          title: At
        description: 'NAME=VALUE: the other free parameters (default: the best set) and conditions (default:
          the observable''s first target)'
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Set Response Surface Api V1 Parameter Sets  Set Id  Response Surface Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/parameter-sets/{set_id}/posterior:
    get:
      tags:
      - parameter-sets
      summary: Set Posterior
      description: 'Posterior samples of the campaign''s last calibration step, replayed from the

        stored runs with that step''s seed; `reproduces_stored_best` says whether the

        replay gives the stored best set.'
      operationId: set_posterior_api_v1_parameter_sets__set_id__posterior_get
      parameters:
      - name: set_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Set Id
      - name: n
        in: query
        required: false
        schema:
          type: integer
          maximum: 2000
          minimum: 10
          description: samples returned
          default: 500
          title: N
        description: samples returned
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Set Posterior Api V1 Parameter Sets  Set Id  Posterior Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/recordings:
    post:
      tags:
      - recordings
      summary: Upload Recording
      description: 'Store a recording, once its experiments can be planned and their DEM

        runs would be valid over the parameters'' ranges (else 422 naming the field).'
      operationId: upload_recording_api_v1_recordings_post
      parameters:
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/Recording'
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Created'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
    get:
      tags:
      - recordings
      summary: List Recordings
      operationId: list_recordings_api_v1_recordings_get
      parameters:
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
          description: page size
          default: 50
          title: Limit
        description: page size
      - name: offset
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000000000
          minimum: 0
          description: items to skip
          default: 0
          title: Offset
        description: items to skip
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Page'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/recordings/{recording_id}:
    get:
      tags:
      - recordings
      summary: Get Recording
      operationId: get_recording_api_v1_recordings__recording_id__get
      parameters:
      - name: recording_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Recording Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: object
                additionalProperties: true
                title: Response Get Recording Api V1 Recordings  Recording Id  Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/diagnoses:
    post:
      tags:
      - diagnoses
      summary: Create Diagnosis
      operationId: create_diagnosis_api_v1_diagnoses_post
      parameters:
      - name: idempotency-key
        in: header
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 200
          - type: 'null'
          title: Idempotency-Key
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/DiagnosisRequest'
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Created'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
    get:
      tags:
      - diagnoses
      summary: List Diagnoses
      operationId: list_diagnoses_api_v1_diagnoses_get
      parameters:
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
          description: page size
          default: 50
          title: Limit
        description: page size
      - name: offset
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000000000
          minimum: 0
          description: items to skip
          default: 0
          title: Offset
        description: items to skip
      - name: recording_id
        in: query
        required: false
        schema:
          anyOf:
          - type: integer
            maximum: 9007199254740992
            minimum: 1
          - type: 'null'
          title: Recording Id
      - name: state
        in: query
        required: false
        schema:
          anyOf:
          - enum:
            - queued
            - running
            - succeeded
            - failed
            - cancelled
            type: string
          - type: 'null'
          title: State
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Page'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/diagnoses/{diagnosis_id}:
    get:
      tags:
      - diagnoses
      summary: Get Diagnosis
      operationId: get_diagnosis_api_v1_diagnoses__diagnosis_id__get
      parameters:
      - name: diagnosis_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Diagnosis Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DiagnosisOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/diagnoses/{diagnosis_id}/report.html:
    get:
      tags:
      - diagnoses
      summary: Diagnosis Html
      operationId: diagnosis_html_api_v1_diagnoses__diagnosis_id__report_html_get
      parameters:
      - name: diagnosis_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Diagnosis Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            text/html:
              schema:
                type: string
        '401':
          description: missing or wrong bearer token
          content:
            text/html:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            text/html:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            text/html:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            text/html:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            text/html:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/diagnoses/{diagnosis_id}/cancel:
    post:
      tags:
      - diagnoses
      summary: Cancel Diagnosis
      description: 'Cancel a queued diagnosis or stop a running one; 409 when it already

        succeeded or failed.'
      operationId: cancel_diagnosis_api_v1_diagnoses__diagnosis_id__cancel_post
      parameters:
      - name: diagnosis_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740992
          minimum: 1
          title: Diagnosis Id
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DiagnosisOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
  /api/v1/effects:
    get:
      tags:
      - diagnoses
      summary: Effects
      description: The candidate effects a diagnosis can try (`surrogate.effects.LIBRARY`).
      operationId: effects_api_v1_effects_get
      parameters:
      - name: authorization
        in: header
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Authorization
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: array
                items:
                  type: object
                  additionalProperties: true
                title: Response Effects Api V1 Effects Get
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '404':
          description: no such object
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '409':
          description: conflict with the object's state or an idempotency key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
        '422':
          description: invalid input; `detail` names the field
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorOut'
components:
  schemas:
    BaselineParameter:
      properties:
        name:
          type: string
          maxLength: 100
          minLength: 1
          title: Name
        fields:
          items:
            type: string
          type: array
          minItems: 1
          title: Fields
          description: scenario fields the parameter sets
        lower:
          anyOf:
          - type: number
          - type: 'null'
          title: Lower
        upper:
          anyOf:
          - type: number
          - type: 'null'
          title: Upper
        value:
          anyOf:
          - type: number
          - type: 'null'
          title: Value
        scale:
          type: string
          enum:
          - linear
          - log
          title: Scale
          default: linear
      additionalProperties: false
      type: object
      required:
      - name
      - fields
      title: BaselineParameter
      description: A parameter to calibrate (``lower`` and ``upper``) or a fixed one (``value``).
    Created:
      properties:
        id:
          type: integer
          title: Id
        created:
          type: boolean
          title: Created
      type: object
      required:
      - id
      - created
      title: Created
    DiagnosisOut:
      properties:
        id:
          type: integer
          title: Id
        recording_id:
          type: integer
          title: Recording Id
        parameter_set_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Parameter Set Id
        job_id:
          type: integer
          title: Job Id
        state:
          type: string
          title: State
        progress:
          type: number
          title: Progress
        verdict:
          anyOf:
          - type: string
          - type: 'null'
          title: Verdict
          description: the verdict's effect, once done
        created:
          type: number
          title: Created
        phase:
          anyOf:
          - type: string
          - type: 'null'
          title: Phase
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
        finished:
          anyOf:
          - type: number
          - type: 'null'
          title: Finished
        options:
          additionalProperties: true
          type: object
          title: Options
        report:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Report
          description: the `millcal.diagnosis/1` report, once succeeded
      type: object
      required:
      - id
      - recording_id
      - job_id
      - state
      - progress
      - created
      - options
      title: DiagnosisOut
    DiagnosisRequest:
      properties:
        recording_id:
          type: integer
          maximum: 9007199254740992.0
          minimum: 1.0
          title: Recording Id
          description: a stored recording
        parameter_set_id:
          anyOf:
          - type: integer
            maximum: 9007199254740992.0
            minimum: 1.0
          - type: 'null'
          title: Parameter Set Id
          description: 'a stored calibrated set: the baseline it fixes and starts from'
        effects:
          anyOf:
          - items:
              type: string
            type: array
            maxItems: 100
            minItems: 1
          - type: 'null'
          title: Effects
          description: 'names of candidate effects (`surrogate.effects.LIBRARY`) to try; default: every
            one that acts on the recording''s experiments'
        runs_per_dim:
          type: integer
          maximum: 100.0
          minimum: 2.0
          title: Runs Per Dim
          description: baseline DEM runs per surrogate input
          default: 5
        seed:
          type: integer
          maximum: 2147483647.0
          minimum: 0.0
          title: Seed
          default: 1
        refine_rounds:
          type: integer
          maximum: 5.0
          minimum: 0.0
          title: Refine Rounds
          description: rounds of DEM runs at the fitted parameters, added to the surrogates before the
            analysis is repeated (at the baseline fit and the leading refits when a mismatch is detected,
            at the baseline fit alone when none is), and one more where the analysis after the last changes
            the verdict; 0 runs the DEM at no fit
          default: 2
        refine_edges:
          type: boolean
          title: Refine Edges
          description: 'runs also at the ends of the leading candidates'' 90 % intervals (profile fits),
            not only at the fits: the surrogates are then checked where an effect trades against the baseline
            parameters'
          default: false
        idempotency_key:
          anyOf:
          - type: string
            maxLength: 200
            minLength: 1
          - type: 'null'
          title: Idempotency Key
          description: the same key again returns the first diagnosis (as the `Idempotency-Key` header
            does)
      additionalProperties: false
      type: object
      required:
      - recording_id
      title: DiagnosisRequest
      description: A diagnosis of a stored recording, optionally against a stored calibrated set.
    ErrorOut:
      properties:
        detail:
          type: string
          title: Detail
        errors:
          anyOf:
          - items:
              $ref: '#/components/schemas/FieldError'
            type: array
          - type: 'null'
          title: Errors
      type: object
      required:
      - detail
      title: ErrorOut
      description: 'Every 4xx answer: ``detail`` says what is wrong and names the field.'
    Experiment:
      properties:
        id:
          type: string
          maxLength: 100
          minLength: 1
          title: Id
        kind:
          type: string
          enum:
          - drum_aor
          - bulk_density
          - mill_power
          - mill_power_series
          title: Kind
        setup:
          additionalProperties: true
          type: object
          title: Setup
        points:
          anyOf:
          - items:
              $ref: '#/components/schemas/Point'
            type: array
          - type: 'null'
          title: Points
        series:
          anyOf:
          - $ref: '#/components/schemas/Series'
          - type: 'null'
      additionalProperties: false
      type: object
      required:
      - id
      - kind
      title: Experiment
    FieldError:
      properties:
        field:
          type: string
          title: Field
        message:
          type: string
          title: Message
      type: object
      required:
      - field
      - message
      title: FieldError
    JobLimits:
      properties:
        max_steps:
          anyOf:
          - type: integer
            maximum: 100000000000.0
            minimum: 1.0
          - type: 'null'
          title: Max Steps
          description: step budget of the run; a scenario planned over it is refused
        wall_time_s:
          anyOf:
          - type: number
            maximum: 2592000.0
            minimum: 1.0
          - type: 'null'
          title: Wall Time S
          description: wall-time limit [s]; a job past it fails and is not retried
      additionalProperties: false
      type: object
      title: JobLimits
      description: A job's own limits (each defaults to the server's).
    JobOut:
      properties:
        id:
          type: integer
          title: Id
        kind:
          type: string
          title: Kind
        state:
          type: string
          title: State
        attempts:
          type: integer
          title: Attempts
        max_attempts:
          type: integer
          title: Max Attempts
        progress:
          type: number
          title: Progress
        simulated_time:
          anyOf:
          - type: number
          - type: 'null'
          title: Simulated Time
        eta_s:
          anyOf:
          - type: number
          - type: 'null'
          title: Eta S
        phase:
          anyOf:
          - type: string
          - type: 'null'
          title: Phase
        parent_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Parent Id
        idempotency_key:
          anyOf:
          - type: string
          - type: 'null'
          title: Idempotency Key
        cancel_requested:
          type: boolean
          title: Cancel Requested
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
        worker:
          anyOf:
          - type: string
          - type: 'null'
          title: Worker
        priority:
          type: integer
          title: Priority
          description: 'claim order, highest first: 20 a single run, 10 a user''s campaign or diagnosis
            and its runs, 0 the reference campaign and its runs'
        max_steps:
          anyOf:
          - type: integer
          - type: 'null'
          title: Max Steps
          description: 'the job''s own step budget (null: the server''s)'
        wall_limit_s:
          anyOf:
          - type: number
          - type: 'null'
          title: Wall Limit S
          description: 'the job''s own wall-time limit [s] (null: the server''s)'
        deadline:
          anyOf:
          - type: number
          - type: 'null'
          title: Deadline
          description: 'while running: when the attempt passes its wall-time limit'
        created:
          type: number
          title: Created
        started:
          anyOf:
          - type: number
          - type: 'null'
          title: Started
        finished:
          anyOf:
          - type: number
          - type: 'null'
          title: Finished
      type: object
      required:
      - id
      - kind
      - state
      - attempts
      - max_attempts
      - progress
      - cancel_requested
      - priority
      - created
      title: JobOut
    Page:
      properties:
        items:
          items:
            additionalProperties: true
            type: object
          type: array
          title: Items
        total:
          type: integer
          title: Total
        limit:
          type: integer
          title: Limit
        offset:
          type: integer
          title: Offset
      type: object
      required:
      - items
      - total
      - limit
      - offset
      title: Page
    Point:
      properties:
        conditions:
          additionalProperties:
            type: number
          type: object
          title: Conditions
        value:
          anyOf:
          - type: number
          - type: 'null'
          title: Value
        sigma:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Sigma
        measured:
          type: boolean
          title: Measured
          default: true
      additionalProperties: false
      type: object
      title: Point
      description: 'A recorded value at some conditions, or (``measured`` false) the record

        that the test ran but could not be read: a drum charge carried round with

        the shell shows no free surface to take an angle from. Such a point has

        neither ``value`` nor ``sigma``; it is evidence all the same (the diagnosis

        weighs how likely the simulation is to be unreadable there).'
    Recording:
      properties:
        schema:
          type: string
          const: millcal.recordings/1
          title: Schema
        name:
          type: string
          maxLength: 200
          minLength: 1
          title: Name
        materials:
          additionalProperties:
            additionalProperties: true
            type: object
          type: object
          title: Materials
        particle:
          additionalProperties: true
          type: object
          title: Particle
        parameters:
          items:
            $ref: '#/components/schemas/BaselineParameter'
          type: array
          title: Parameters
        experiments:
          items:
            $ref: '#/components/schemas/Experiment'
          type: array
          maxItems: 1000
          minItems: 1
          title: Experiments
      additionalProperties: false
      type: object
      required:
      - schema
      - name
      - experiments
      title: Recording
      description: A ``millcal.recordings/1`` document.
    Series:
      properties:
        t:
          items:
            type: number
          type: array
          maxItems: 100000
          minItems: 2
          title: T
        value:
          items:
            type: number
          type: array
          maxItems: 100000
          minItems: 2
          title: Value
        sigma:
          anyOf:
          - type: number
          - items:
              type: number
            type: array
          title: Sigma
        conditions:
          additionalProperties:
            type: number
          type: object
          title: Conditions
      additionalProperties: false
      type: object
      required:
      - t
      - value
      - sigma
      title: Series
    SimulateRequest:
      properties:
        kind:
          type: string
          const: simulate
          title: Kind
          default: simulate
        scenario:
          additionalProperties: true
          type: object
          title: Scenario
          description: a scenario config (see `millcal simulate`)
        set:
          items:
            type: string
          type: array
          maxItems: 100
          title: Set
          description: NAME=VALUE overrides
        limits:
          $ref: '#/components/schemas/JobLimits'
          description: 'the job''s step budget and wall-time limit (default: the server''s)'
      additionalProperties: false
      type: object
      required:
      - scenario
      title: SimulateRequest
      description: 'A single simulation: a scenario config and dotted-name overrides.'
