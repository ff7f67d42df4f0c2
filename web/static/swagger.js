"use strict";
// Starts Swagger UI on the schema the page names: a served file, since the CSP runs no inline script.
document.addEventListener("DOMContentLoaded", () => {
  const box = document.getElementById("swagger-ui");
  SwaggerUIBundle({
    url: box.dataset.openapiUrl, dom_id: "#swagger-ui", layout: "BaseLayout", deepLinking: true,
    showExtensions: true, showCommonExtensions: true, validatorUrl: null,  // the validator's badge is a remote image
    presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset],
  });
});
