services:
  grasp:
    build: .
    ports:
      - "8000:8000"
    environment:
      GRASP_MODEL_STORE_DIR: /srv/model_store
      GRASP_MODEL_NAME: grasp-forest
    volumes:
      - ./model_store:/srv/model_store
